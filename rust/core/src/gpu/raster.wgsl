// Id rasterisation (DESIGN.md §3): every layer-0 cell is drawn as its two triangles, split along the
// (0,0)–(1,1) diagonal, and each id pixel records (cell + 1, u, v, camera z). Vertices are fetched
// from storage buffers by vertex_index, so no per-cell vertex buffer is built.

struct Uniforms {
    // clip = clip_from_world * vec4(p, 1); clip.w is the camera-space z.
    clip_from_world: mat4x4<f32>,
}

@group(0) @binding(0) var<uniform> uniforms: Uniforms;
@group(0) @binding(1) var<storage, read> positions: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> cells: array<vec4<u32>>;

struct VertexOut {
    @builtin(position) position: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) z: f32,
    @location(2) @interpolate(flat) cell: u32,
}

@vertex
fn vs_main(@builtin(vertex_index) vertex: u32) -> VertexOut {
    let cell = vertex / 6u;
    // Triangles (P00, P10, P11) and (P00, P11, P01).
    var corner_of = array<u32, 6>(0u, 1u, 2u, 0u, 2u, 3u);
    var corner_uv = array<vec2<f32>, 4>(vec2(0.0, 0.0), vec2(1.0, 0.0), vec2(1.0, 1.0), vec2(0.0, 1.0));
    let corner = corner_of[vertex % 6u];
    let p = positions[cells[cell][corner]].xyz;
    var out: VertexOut;
    out.position = uniforms.clip_from_world * vec4(p, 1.0);
    out.uv = corner_uv[corner];
    out.z = out.position.w;
    out.cell = cell;
    return out;
}

// Full output: (cell + 1, u bits, v bits, z bits).
@fragment
fn fs_full(in: VertexOut) -> @location(0) vec4<u32> {
    return vec4(in.cell + 1u, bitcast<u32>(in.uv.x), bitcast<u32>(in.uv.y), bitcast<u32>(in.z));
}

// Compact output for views: (cell + 1, u and v as 16-bit unorm), half the readback.
@fragment
fn fs_ids(in: VertexOut) -> @location(0) vec2<u32> {
    return vec2(in.cell + 1u, pack2x16unorm(clamp(in.uv, vec2(0.0), vec2(1.0))));
}
