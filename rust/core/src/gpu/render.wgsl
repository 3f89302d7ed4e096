// Textured rendering (DESIGN.md §5): the layer-0 cells as their two triangles with atlas
// coordinates, depth-tested; the atlas (RGBA float32) filtered bilinearly by hand with
// textureLoad, so no float32-filtering feature is needed and the result is exact f32.

struct Uniforms {
    clip_from_world: mat4x4<f32>,
}

@group(0) @binding(0) var<uniform> uniforms: Uniforms;
@group(0) @binding(1) var atlas: texture_2d<f32>;

struct VertexOut {
    @builtin(position) position: vec4<f32>,
    // Atlas coordinates in texels, texel centres at +0.5.
    @location(0) uv: vec2<f32>,
}

@vertex
fn vs_main(@location(0) p: vec3<f32>, @location(1) uv: vec2<f32>) -> VertexOut {
    var out: VertexOut;
    out.position = uniforms.clip_from_world * vec4(p, 1.0);
    out.uv = uv;
    return out;
}

@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    let size = vec2<i32>(textureDimensions(atlas));
    let x = in.uv - vec2(0.5);
    let i0 = floor(x);
    let f = x - i0;
    let a = vec2<i32>(i0);
    let hi = size - vec2(1);
    let c00 = textureLoad(atlas, clamp(a, vec2(0), hi), 0);
    let c10 = textureLoad(atlas, clamp(a + vec2(1, 0), vec2(0), hi), 0);
    let c01 = textureLoad(atlas, clamp(a + vec2(0, 1), vec2(0), hi), 0);
    let c11 = textureLoad(atlas, clamp(a + vec2(1, 1), vec2(0), hi), 0);
    return mix(mix(c00, c10, f.x), mix(c01, c11, f.x), f.y);
}
