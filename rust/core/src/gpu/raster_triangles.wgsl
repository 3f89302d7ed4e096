// Id rasterisation of a triangle mesh (DESIGN.md §3) from its own triangles: a triangle splits
// into three quad cells (corner, edge midpoint, centroid, edge midpoint), and the pixel's cell
// and (u, v) follow from its barycentrics b — the same linear maps as drawing the cells' own
// triangles, with a sixth of the vertices.
//   corner k's cell is where b_k is largest; with n = k + 1, p = k − 1 (mod 3):
//   triangle A (u ≥ v) when b_n ≥ b_p: u = 2 b_n + b_p, v = 3 b_p
//   triangle B otherwise:               u = 3 b_n,       v = 2 b_p + b_n

struct Uniforms {
    clip_from_world: mat4x4<f32>,
}

@group(0) @binding(0) var<uniform> uniforms: Uniforms;
@group(0) @binding(1) var<storage, read> positions: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> triangles: array<vec4<u32>>;

struct VertexOut {
    @builtin(position) position: vec4<f32>,
    @location(0) bary: vec3<f32>,
    @location(1) z: f32,
    @location(2) @interpolate(flat) triangle: u32,
}

@vertex
fn vs_main(@builtin(vertex_index) vertex: u32) -> VertexOut {
    let t = vertex / 3u;
    let k = vertex % 3u;
    let p = positions[triangles[t][k]].xyz;
    var out: VertexOut;
    out.position = uniforms.clip_from_world * vec4(p, 1.0);
    out.bary = vec3(f32(k == 0u), f32(k == 1u), f32(k == 2u));
    out.z = out.position.w;
    out.triangle = t;
    return out;
}

struct CellUv {
    cell: u32,
    uv: vec2<f32>,
}

fn cell_uv(in: VertexOut) -> CellUv {
    let b = in.bary;
    var k = 2u;
    if b.x >= b.y && b.x >= b.z {
        k = 0u;
    } else if b.y >= b.z {
        k = 1u;
    }
    let bn = b[(k + 1u) % 3u];
    let bp = b[(k + 2u) % 3u];
    var uv: vec2<f32>;
    if bn >= bp {
        uv = vec2(2.0 * bn + bp, 3.0 * bp);
    } else {
        uv = vec2(3.0 * bn, 2.0 * bp + bn);
    }
    return CellUv(3u * in.triangle + k, clamp(uv, vec2(0.0), vec2(1.0)));
}

@fragment
fn fs_full(in: VertexOut) -> @location(0) vec4<u32> {
    let c = cell_uv(in);
    return vec4(c.cell + 1u, bitcast<u32>(c.uv.x), bitcast<u32>(c.uv.y), bitcast<u32>(in.z));
}

@fragment
fn fs_ids(in: VertexOut) -> @location(0) vec2<u32> {
    let c = cell_uv(in);
    return vec2(c.cell + 1u, pack2x16unorm(c.uv));
}
