// Offscreen arm-scene shader. Output is luminance in the red channel of an R8Unorm target; one
// frame is one viewport (+ scissor) of the target, whose top-left pixel is the frame's `origin`.
//
// Boxes: instanced unit cube, Lambert + ambient, flat per face. Floor: ray-cast per pixel in a
// frame-filling quad, rendered once per frame slot at start-up (it never changes).
//
// Everything a frame's pixels depend on is computed in frame-local coordinates, so a frame
// comes out byte-identical wherever it sits in the atlas: vertices are snapped to the
// rasterizer's subpixel grid (coverage), and box depth is the analytic ray-plane distance from
// the frame-local pixel centre (not the rasterizer's interpolation, whose rounding depends on
// the absolute position in the target).

struct Globals {
    view_proj: mat4x4<f32>,
    // xyz: camera position; w: 1 / far.
    eye: vec4<f32>,
    // xyz: unit view direction; w: unused.
    forward: vec4<f32>,
    // xyz: unit camera right; w: tan(fov_x / 2).
    right: vec4<f32>,
    // xyz: unit camera up; w: tan(fov_y / 2).
    up: vec4<f32>,
    // xyz: unit vector toward the light; w: ambient fraction.
    light: vec4<f32>,
    // x, y: frame width, height (px); z: half the floor side (m); w: floor luminance.
    frame: vec4<f32>,
    // x: background luminance; yzw: unused.
    misc: vec4<f32>,
};

@group(0) @binding(0) var<uniform> g: Globals;

// View ray direction through a frame-local pixel position (px), scaled so that
// dot(dir, forward) = 1: the ray parameter t is then the view-space depth.
fn view_ray(px: vec2<f32>) -> vec3<f32> {
    let ndc = vec2<f32>(px.x / g.frame.x * 2.0 - 1.0, 1.0 - px.y / g.frame.y * 2.0);
    return g.forward.xyz + ndc.x * g.right.w * g.right.xyz + ndc.y * g.up.w * g.up.xyz;
}

// Whether the ray `dir` from the eye crosses z = 0 inside the floor square.
fn ray_hits_floor(dir: vec3<f32>) -> bool {
    if (dir.z >= 0.0) {
        return false;
    }
    let hit = g.eye.xyz + (-g.eye.z / dir.z) * dir;
    return abs(hit.x) <= g.frame.z && abs(hit.y) <= g.frame.z;
}

struct BoxIn {
    // Unit-cube corner in [-1, 1]^3 and the face normal (one of +-e_i).
    @location(0) corner: vec3<f32>,
    @location(1) normal: vec3<f32>,
    // Per instance: local axes in world (xyz) with the half extent along each (w), the centre
    // (xyz) and albedo (w), and the top-left pixel of the frame's viewport.
    @location(2) axis_x: vec4<f32>,
    @location(3) axis_y: vec4<f32>,
    @location(4) axis_z: vec4<f32>,
    @location(5) center: vec4<f32>,
    @location(6) origin: vec2<f32>,
};

struct BoxOut {
    @builtin(position) pos: vec4<f32>,
    @location(0) @interpolate(flat) shade: f32,
    // Face plane: outward unit normal (xyz) and its offset dot(normal, point on face) (w).
    @location(1) @interpolate(flat) plane: vec4<f32>,
    @location(2) @interpolate(flat) origin: vec2<f32>,
};

// Snaps the vertex to the rasterizer's 1/256-pixel grid within the frame, keeping w (so clipping
// is unchanged). The viewport offset is then added to an already-snapped position, which the
// fixed-point conversion reproduces exactly instead of rounding twice.
fn snap(clip: vec4<f32>) -> vec4<f32> {
    if (clip.w <= 1e-6) {
        return clip;
    }
    let units = g.frame.xy * 128.0; // subpixel steps per NDC unit: (size / 2) * 256
    let q = round(clip.xy / clip.w * units) / units;
    return vec4<f32>(q * clip.w, clip.z, clip.w);
}

@vertex
fn vs_box(v: BoxIn) -> BoxOut {
    let p = v.corner * vec3<f32>(v.axis_x.w, v.axis_y.w, v.axis_z.w);
    let world = v.center.xyz + v.axis_x.xyz * p.x + v.axis_y.xyz * p.y + v.axis_z.xyz * p.z;
    let n = normalize(v.axis_x.xyz * v.normal.x + v.axis_y.xyz * v.normal.y + v.axis_z.xyz * v.normal.z);
    let face_centre = v.center.xyz + (v.axis_x.xyz * v.axis_x.w * v.normal.x
        + v.axis_y.xyz * v.axis_y.w * v.normal.y + v.axis_z.xyz * v.axis_z.w * v.normal.z);
    var out: BoxOut;
    out.origin = v.origin;
    out.plane = vec4<f32>(n, dot(n, face_centre));
    // Back faces are dropped here, from the face's outward normal and centre, so all vertices
    // of a face decide alike and nothing depends on triangle winding or on the handedness of
    // the axes.
    if (dot(n, g.eye.xyz - face_centre) <= 0.0) {
        out.pos = vec4<f32>(0.0, 0.0, -1.0, 1.0); // zero area and outside the depth range
        out.shade = 0.0;
        return out;
    }
    let lambert = max(dot(n, g.light.xyz), 0.0);
    out.pos = snap(g.view_proj * vec4<f32>(world, 1.0));
    out.shade = clamp(v.center.w * (g.light.w + (1.0 - g.light.w) * lambert), 0.0, 1.0);
    return out;
}

struct BoxFrag {
    @location(0) color: vec4<f32>,
    @builtin(frag_depth) depth: f32,
};

@fragment
fn fs_box(in: BoxOut) -> BoxFrag {
    let dir = view_ray(in.pos.xy - in.origin);
    let n = in.plane.xyz;
    // Front face: n . dir < 0 for rays that hit it. A pixel centre just outside a nearly
    // edge-on face (subpixel snapping) can give a useless t; push those to the back.
    let denom = dot(n, dir);
    var t = (in.plane.w - dot(n, g.eye.xyz)) / denom;
    if (!(denom < 0.0) || !(t > 0.0)) {
        t = 1e30;
    }
    // The floor is pre-rendered without depth; a box point above z = 0 is always in front of
    // it (the camera is above the floor). Hide box parts below the floor where the view ray
    // crosses z = 0 inside the floor square (-0.1 mm so a face resting on z = 0 stays whole).
    let hit_z = g.eye.z + t * dir.z;
    if (hit_z < -1e-4 && ray_hits_floor(dir)) {
        discard;
    }
    var out: BoxFrag;
    out.color = vec4<f32>(in.shade, 0.0, 0.0, 1.0);
    out.depth = clamp(t * g.eye.w, 0.0, 0.9999999);
    return out;
}

struct FloorOut {
    @builtin(position) pos: vec4<f32>,
    @location(0) @interpolate(flat) origin: vec2<f32>,
};

@vertex
fn vs_floor(@builtin(vertex_index) i: u32, @location(0) origin: vec2<f32>) -> FloorOut {
    // Two triangles covering the frame exactly (NDC corners are exact in the viewport transform).
    var xy = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, 1.0),
    );
    var out: FloorOut;
    out.pos = vec4<f32>(xy[i], 1.0, 1.0);
    out.origin = origin;
    return out;
}

@fragment
fn fs_floor(in: FloorOut) -> @location(0) vec4<f32> {
    let dir = view_ray(in.pos.xy - in.origin);
    if (!ray_hits_floor(dir)) {
        discard;
    }
    // Floor beyond the far plane is not drawn either (t is view-space depth).
    if (-g.eye.z / dir.z > 1.0 / g.eye.w) {
        discard;
    }
    return vec4<f32>(g.frame.w, 0.0, 0.0, 1.0);
}
