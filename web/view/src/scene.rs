//! Scene geometry: the QUBE-Servo 2 with its pendulum module and the IP02 cart on its track, in
//! world coordinates, with planar shadows on the floor; and the orbit camera that frames them.
//!
//! What is drawn, and where it comes from: link lengths, track length and the stops come from the
//! plant's parameters (DESIGN §3); the QUBE-Servo 2 is the black cube with the LED strip along its top
//! edge by which Quanser says it is recognised ("you can easily recognize it by the LED strip at the
//! top", Quanser blog, *QUBE-Servo Curriculum Doubles Its Lab Exercises*), lit in the colour the
//! controller commands ([`lab_core::control::led`]); the pendulum module is the rotary arm on the motor
//! hub with the pendulum encoder at its tip. The cube's edge (102 mm), hub heights and the cart's
//! blocks are drawing choices in the products' proportions, not measured dimensions.
//!
//! World frame: metres, `z` up, origin at the top of the QUBE's body on the motor axis. The arm
//! turns about `z` by `θ`; the pendulum hangs from the arm tip and turns about the arm's axis by
//! `α` (α = 0 upright). Transform names read `to_from`: `world_from_arm` maps arm-frame points to
//! world points.

use glam::{Mat3, Mat4, Vec3};

/// One vertex: world position, normal and linear RGBA colour.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Vertex {
    /// World position (m).
    pub position: [f32; 3],
    /// Unit normal.
    pub normal: [f32; 3],
    /// Linear RGBA colour.
    pub color: [f32; 4],
}

impl Vertex {
    /// Size of one vertex in bytes.
    pub const SIZE: usize = size_of::<Self>();
}

/// A triangle list being built.
#[derive(Default)]
pub struct Mesh {
    /// Vertices, three per triangle.
    pub vertices: Vec<Vertex>,
}

impl Mesh {
    /// An empty mesh with room for `n` vertices.
    pub fn with_capacity(n: usize) -> Self {
        Self { vertices: Vec::with_capacity(n) }
    }

    fn quad(&mut self, c: [Vec3; 4], normal: Vec3, color: [f32; 4]) {
        let n = normal.to_array();
        for i in [0, 1, 2, 0, 2, 3] {
            self.vertices.push(Vertex { position: c[i].to_array(), normal: n, color });
        }
    }

    /// An oriented box: `center`, half-extents along the columns of `axes` (orthonormal).
    pub fn oriented_box(&mut self, center: Vec3, axes: Mat3, half: Vec3, color: [f32; 4]) {
        let (ax, ay, az) = (axes.x_axis * half.x, axes.y_axis * half.y, axes.z_axis * half.z);
        let p = |sx: f32, sy: f32, sz: f32| center + ax * sx + ay * sy + az * sz;
        let faces: [(Vec3, [Vec3; 4]); 6] = [
            (axes.x_axis, [p(1., -1., -1.), p(1., 1., -1.), p(1., 1., 1.), p(1., -1., 1.)]),
            (-axes.x_axis, [p(-1., 1., -1.), p(-1., -1., -1.), p(-1., -1., 1.), p(-1., 1., 1.)]),
            (axes.y_axis, [p(1., 1., -1.), p(-1., 1., -1.), p(-1., 1., 1.), p(1., 1., 1.)]),
            (-axes.y_axis, [p(-1., -1., -1.), p(1., -1., -1.), p(1., -1., 1.), p(-1., -1., 1.)]),
            (axes.z_axis, [p(-1., -1., 1.), p(1., -1., 1.), p(1., 1., 1.), p(-1., 1., 1.)]),
            (-axes.z_axis, [p(-1., 1., -1.), p(1., 1., -1.), p(1., -1., -1.), p(-1., -1., -1.)]),
        ];
        for (n, c) in faces {
            self.quad(c, n, color);
        }
    }

    /// A closed cylinder of `radius` from `a` to `b` with `segments` sides (smooth sides, flat caps).
    pub fn cylinder(&mut self, a: Vec3, b: Vec3, radius: f32, segments: usize, color: [f32; 4]) {
        let d = b - a;
        let len = d.length();
        if len <= f32::EPSILON || segments < 3 {
            return;
        }
        let x = d / len;
        let helper = if x.z.abs() < 0.9 { Vec3::Z } else { Vec3::X };
        let u = helper.cross(x).normalize();
        let v = x.cross(u);
        let ring = |k: usize| {
            let t = core::f32::consts::TAU * (k % segments) as f32 / segments as f32;
            u * t.cos() + v * t.sin()
        };
        let mut push =
            |p: Vec3, n: Vec3| self.vertices.push(Vertex { position: p.to_array(), normal: n.to_array(), color });
        for k in 0..segments {
            let (r0, r1) = (ring(k), ring(k + 1));
            let (a0, a1, b0, b1) = (a + r0 * radius, a + r1 * radius, b + r0 * radius, b + r1 * radius);
            for (p, n) in [(a0, r0), (a1, r1), (b1, r1), (a0, r0), (b1, r1), (b0, r0)] {
                push(p, n);
            }
            for (p, n) in [(a, -x), (a1, -x), (a0, -x), (b, x), (b0, x), (b1, x)] {
                push(p, n);
            }
        }
    }

    /// A glowing (unlit) box: drawn in `color` whatever the light (the shader's zero-normal case).
    pub fn glowing_box(&mut self, center: Vec3, axes: Mat3, half: Vec3, color: [f32; 4]) {
        let start = self.vertices.len();
        self.oriented_box(center, axes, half, color);
        for v in &mut self.vertices[start..] {
            v.normal = [0.0; 3];
        }
    }

    /// Shadows of the vertices from `start` on: each triangle flattened along [`LIGHT_DIR`] onto the
    /// plane `z = floor_z` (just above it), in translucent black. Appended to the mesh.
    pub fn cast_shadow(&mut self, start: usize, floor_z: f32, strength: f32) {
        let light = LIGHT_DIR;
        let end = self.vertices.len();
        for i in start..end {
            let p = Vec3::from_array(self.vertices[i].position);
            let t = (p.z - floor_z) / light.z;
            let q = Vec3::new(p.x - light.x * t, p.y - light.y * t, floor_z + 0.0008);
            self.vertices.push(Vertex { position: q.to_array(), normal: [0.0; 3], color: [0.0, 0.0, 0.0, strength] });
        }
    }

    /// A bar of square cross-section `thickness` from `a` to `b`.
    pub fn bar(&mut self, a: Vec3, b: Vec3, thickness: f32, color: [f32; 4]) {
        let d = b - a;
        let len = d.length();
        if len <= f32::EPSILON {
            return;
        }
        let x = d / len;
        let helper = if x.z.abs() < 0.9 { Vec3::Z } else { Vec3::X };
        let y = helper.cross(x).normalize();
        let z = x.cross(y);
        self.oriented_box(
            (a + b) * 0.5,
            Mat3::from_cols(x, y, z),
            Vec3::new(0.5 * len, thickness * 0.5, thickness * 0.5),
            color,
        );
    }
}

/// Colours of the scene (linear RGB).
pub mod palette {
    /// QUBE body (black).
    pub const BODY: [f32; 4] = [0.018, 0.018, 0.02, 1.0];
    /// QUBE top panel, a shade lighter than the body.
    pub const TOP: [f32; 4] = [0.04, 0.04, 0.045, 1.0];
    /// Floor / table.
    pub const FLOOR: [f32; 4] = [0.05, 0.055, 0.06, 1.0];
    /// Anodised aluminium (rotary arm, track).
    pub const ALUMINIUM: [f32; 4] = [0.55, 0.56, 0.58, 1.0];
    /// Pendulum link.
    pub const PENDULUM: [f32; 4] = [0.90, 0.30, 0.04, 1.0];
    /// Motor hub, encoder housings.
    pub const HUB: [f32; 4] = [0.20, 0.21, 0.23, 1.0];
    /// Black plastic and anodised parts (encoder bodies, cart).
    pub const DARK: [f32; 4] = [0.03, 0.03, 0.035, 1.0];
    /// Track end stops.
    pub const LIMIT: [f32; 4] = [0.6, 0.08, 0.08, 1.0];
    /// Steel shaft and rack.
    pub const STEEL: [f32; 4] = [0.35, 0.36, 0.38, 1.0];
}

/// Direction towards the light (world, unit): the shader's key light and the shadows' projection.
pub const LIGHT_DIR: Vec3 = Vec3::new(0.371_390_7, -0.557_086, 0.742_781_4);

/// Linear RGB of an LED colour command (0–255 per channel), brightened so that the dim command
/// values the rig uses read as a lit strip.
pub fn led_color(rgb: [u8; 3]) -> [f32; 4] {
    let m = f32::from(rgb.into_iter().max().unwrap_or(0).max(1));
    let c = |v: u8| 0.08 + 0.92 * f32::from(v) / m;
    if rgb == [0; 3] {
        [0.02, 0.02, 0.02, 1.0]
    } else {
        [c(rgb[0]), c(rgb[1]), c(rgb[2]), 1.0]
    }
}

/// Geometry of the QUBE-Servo 2 with its pendulum module.
#[derive(Clone, Copy, Debug)]
pub struct FurutaGeometry {
    /// Arm length from the motor axis to the pendulum pivot (m).
    pub arm_length_m: f32,
    /// Pendulum length (m).
    pub pendulum_length_m: f32,
}

/// World position of the pendulum pivot (arm tip) for arm angle `theta`.
pub fn furuta_arm_tip(geom: &FurutaGeometry, theta: f32) -> Vec3 {
    let world_from_arm = Mat3::from_rotation_z(theta);
    ARM_HEIGHT + world_from_arm * Vec3::new(geom.arm_length_m, 0.0, 0.0)
}

/// World position of the pendulum's free end for arm angle `theta` and pendulum angle `alpha`.
///
/// The pendulum turns about the arm axis (arm frame `x`); `α = 0` points up, positive `α` turns
/// counter-clockwise seen from the arm tip looking towards the motor axis.
pub fn furuta_pendulum_end(geom: &FurutaGeometry, theta: f32, alpha: f32) -> Vec3 {
    let world_from_arm = Mat3::from_rotation_z(theta);
    let arm_from_pendulum = Mat3::from_rotation_x(-alpha);
    furuta_arm_tip(geom, theta) + world_from_arm * (arm_from_pendulum * Vec3::new(0.0, 0.0, geom.pendulum_length_m))
}

/// Height of the arm above the body's top face (m): the pendulum module's hub on the motor shaft.
pub const ARM_HEIGHT: Vec3 = Vec3::new(0.0, 0.0, 0.02);

/// Half the QUBE's cube edge (m).
const QUBE_HALF_M: f32 = 0.051;

/// Height of the table the QUBE stands on (m, world `z`).
pub const FURUTA_FLOOR_Z: f32 = -2.0 * QUBE_HALF_M;

/// The Furuta pendulum at `(theta, alpha)`, its LED strip lit in `led`.
pub fn furuta_mesh(geom: &FurutaGeometry, theta: f32, alpha: f32, led: [f32; 4]) -> Mesh {
    let mut m = Mesh::with_capacity(2048);
    let h = QUBE_HALF_M;
    m.oriented_box(
        Vec3::new(0.0, 0.0, FURUTA_FLOOR_Z - 0.0025),
        Mat3::IDENTITY,
        Vec3::new(0.45, 0.45, 0.0025),
        palette::FLOOR,
    );
    // The cube, its top panel and the LED strip round the top edge.
    m.oriented_box(Vec3::new(0.0, 0.0, -h), Mat3::IDENTITY, Vec3::new(h, h, h - 0.004), palette::BODY);
    m.oriented_box(Vec3::new(0.0, 0.0, -0.002), Mat3::IDENTITY, Vec3::new(h - 0.002, h - 0.002, 0.002), palette::TOP);
    let strip = 0.0035;
    let z = -0.004 - strip;
    for (c, half) in [
        (Vec3::new(h, 0.0, z), Vec3::new(0.0008, h, strip)),
        (Vec3::new(-h, 0.0, z), Vec3::new(0.0008, h, strip)),
        (Vec3::new(0.0, h, z), Vec3::new(h, 0.0008, strip)),
        (Vec3::new(0.0, -h, z), Vec3::new(h, 0.0008, strip)),
    ] {
        m.glowing_box(c, Mat3::IDENTITY, half, led);
    }
    // Feet.
    for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
        let c = Vec3::new(sx * (h - 0.01), sy * (h - 0.01), FURUTA_FLOOR_Z + 0.002);
        m.cylinder(c - Vec3::Z * 0.002, c + Vec3::Z * 0.002, 0.007, 10, palette::DARK);
    }
    let start = m.vertices.len();
    furuta_links(&mut m, geom, theta, alpha, 1.0);
    m.cast_shadow(start, FURUTA_FLOOR_Z, 0.45);
    m
}

/// The moving parts of the Furuta pendulum (hub, arm, pendulum encoder, pendulum), with opacity
/// `opacity`.
pub fn furuta_links(m: &mut Mesh, geom: &FurutaGeometry, theta: f32, alpha: f32, opacity: f32) {
    let a = |c: [f32; 4]| [c[0], c[1], c[2], c[3] * opacity];
    let world_from_arm = Mat3::from_rotation_z(theta);
    // The module's round hub on the motor shaft, the arm from it to the encoder at the tip.
    m.cylinder(Vec3::ZERO, ARM_HEIGHT + Vec3::Z * 0.006, 0.014, 20, a(palette::HUB));
    let tip = furuta_arm_tip(geom, theta);
    let along = world_from_arm * Vec3::X;
    m.oriented_box(
        (ARM_HEIGHT + tip) * 0.5,
        world_from_arm,
        Vec3::new(0.5 * geom.arm_length_m, 0.0045, 0.0035),
        a(palette::ALUMINIUM),
    );
    m.cylinder(tip - along * 0.012, tip - along * 0.001, 0.009, 16, a(palette::DARK));
    // The pendulum hangs from the encoder shaft, just outside the arm's tip.
    let pivot = tip + along * 0.004;
    let end = furuta_pendulum_end(geom, theta, alpha) + along * 0.004;
    m.cylinder(tip - along * 0.001, pivot + along * 0.003, 0.003, 10, a(palette::STEEL));
    m.cylinder(pivot, end, 0.0048, 12, a(palette::PENDULUM));
}

/// The drawing of either system.
#[derive(Clone, Copy, Debug)]
pub enum Geometry {
    /// QUBE-Servo 2.
    Furuta(FurutaGeometry),
    /// IP02.
    Cartpole(CartpoleGeometry),
}

impl Geometry {
    /// The geometry of a system's plant parameters.
    pub fn of(model: &lab_core::systems::AnalyticModel) -> Self {
        match model {
            lab_core::systems::AnalyticModel::Furuta(m) => Self::Furuta(FurutaGeometry {
                arm_length_m: m.params.arm_length_m as f32,
                pendulum_length_m: m.params.pendulum_length_m as f32,
            }),
            lab_core::systems::AnalyticModel::Cartpole(m) => Self::Cartpole(CartpoleGeometry {
                pendulum_length_m: m.params.pendulum_length_m as f32,
                track_half_length_m: m.params.track_half_length_m as f32,
            }),
        }
    }

    /// The scene at `q`, with a translucent ghost at `ghost` if given, the QUBE's LED strip lit in
    /// the commanded colour `led_rgb`.
    pub fn mesh(&self, q: [f64; 2], ghost: Option<[f64; 2]>, led_rgb: [u8; 3]) -> Mesh {
        let (a, b) = (q[0] as f32, q[1] as f32);
        match self {
            Self::Furuta(g) => {
                let mut m = furuta_mesh(g, a, b, led_color(led_rgb));
                if let Some(gq) = ghost {
                    furuta_links(&mut m, g, gq[0] as f32, gq[1] as f32, 0.35);
                }
                m
            }
            Self::Cartpole(g) => {
                let mut m = cartpole_mesh(g, a, b);
                if let Some(gq) = ghost {
                    cartpole_links(&mut m, g, gq[0] as f32, gq[1] as f32, 0.35);
                }
                m
            }
        }
    }

    /// The pendulum's pivot and free end in world coordinates at `q`.
    pub fn pendulum_segment(&self, q: [f64; 2]) -> (Vec3, Vec3) {
        let (a, b) = (q[0] as f32, q[1] as f32);
        match self {
            Self::Furuta(g) => (furuta_arm_tip(g, a), furuta_pendulum_end(g, a, b)),
            Self::Cartpole(g) => (cartpole_pivot(a), cartpole_pendulum_end(g, a, b)),
        }
    }

    /// The default view direction for this system (before framing).
    pub fn default_camera(&self) -> OrbitCamera {
        match self {
            Self::Furuta(_) => OrbitCamera::default(),
            Self::Cartpole(_) => OrbitCamera::cartpole(),
        }
    }

    /// Points that bound everything the system can reach: the base (cube or track with its stops)
    /// and the pendulum's free end at every angle, for every arm angle or cart position.
    pub fn reach_points(&self) -> Vec<Vec3> {
        let mut pts = Vec::with_capacity(512);
        let angles = |n: usize| (0..n).map(move |k| core::f32::consts::TAU * k as f32 / n as f32);
        match self {
            Self::Furuta(g) => {
                let h = QUBE_HALF_M;
                for (x, y) in [(-h, -h), (h, -h), (h, h), (-h, h)] {
                    pts.push(Vec3::new(x, y, FURUTA_FLOOR_Z));
                    pts.push(Vec3::new(x, y, 0.0));
                }
                for theta in angles(24) {
                    pts.push(furuta_arm_tip(g, theta));
                    for alpha in angles(16) {
                        pts.push(furuta_pendulum_end(g, theta, alpha));
                    }
                }
            }
            Self::Cartpole(g) => {
                let half = g.track_half_length_m + CART_STOP_OFFSET_M + 0.01;
                for x in [-half, half] {
                    pts.push(Vec3::new(x, 0.0, 0.0));
                    pts.push(Vec3::new(x, 0.0, 0.17));
                }
                for x in [-g.track_half_length_m, g.track_half_length_m] {
                    for alpha in angles(24) {
                        pts.push(cartpole_pendulum_end(g, x, alpha));
                    }
                }
            }
        }
        pts
    }

    /// The camera that frames the whole system in a viewport of `aspect` (width / height), looking
    /// from `direction`'s azimuth and elevation.
    pub fn framed_camera(&self, direction: &OrbitCamera, aspect: f32) -> OrbitCamera {
        direction.framed(&self.reach_points(), aspect, 0.9)
    }

    /// Height of the floor the shadows fall on (m, world `z`).
    pub fn floor_z(&self) -> f32 {
        match self {
            Self::Furuta(_) => FURUTA_FLOOR_Z,
            Self::Cartpole(_) => CARTPOLE_FLOOR_Z,
        }
    }
}

/// Distance from point `p` to the segment `a`–`b` (2D, pixels).
pub fn distance_to_segment(p: [f32; 2], a: [f32; 2], b: [f32; 2]) -> f32 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let (cx, cy) = (a[0] + t * dx - p[0], a[1] + t * dy - p[1]);
    (cx * cx + cy * cy).sqrt()
}

/// The pendulum angle that points the pendulum (seen on screen) towards the pointer: the pointer's
/// offset from the projected pivot decomposed on the projected directions at `α = 0` and `α = π/2`
/// (exact when the view faces the pendulum's plane, within a few degrees in oblique perspective).
pub fn angle_towards(pointer: [f32; 2], pivot: [f32; 2], up: [f32; 2], quarter: [f32; 2]) -> Option<f64> {
    let u = [up[0] - pivot[0], up[1] - pivot[1]];
    let v = [quarter[0] - pivot[0], quarter[1] - pivot[1]];
    let p = [pointer[0] - pivot[0], pointer[1] - pivot[1]];
    let det = u[0] * v[1] - u[1] * v[0];
    if det.abs() < 1e-3 * (u[0] * u[0] + u[1] * u[1]).max(1e-6) {
        return None;
    }
    let a = (p[0] * v[1] - p[1] * v[0]) / det;
    let b = (u[0] * p[1] - u[1] * p[0]) / det;
    Some(f64::from(b).atan2(f64::from(a)))
}

/// An orbit camera around a target point.
#[derive(Clone, Copy, Debug)]
pub struct OrbitCamera {
    /// Point looked at (world, m).
    pub target: Vec3,
    /// Distance from the target (m).
    pub distance_m: f32,
    /// Azimuth about `z` (rad).
    pub azimuth_rad: f32,
    /// Elevation above the `xy` plane (rad).
    pub elevation_rad: f32,
    /// Vertical field of view (rad).
    pub fov_y_rad: f32,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        Self {
            target: Vec3::new(0.0, 0.0, 0.02),
            distance_m: 0.62,
            azimuth_rad: -0.9,
            elevation_rad: 0.32,
            fov_y_rad: 0.75,
        }
    }
}

impl OrbitCamera {
    /// World position of the eye.
    pub fn eye(&self) -> Vec3 {
        let (se, ce) = self.elevation_rad.sin_cos();
        let (sa, ca) = self.azimuth_rad.sin_cos();
        self.target + self.distance_m * Vec3::new(ce * ca, ce * sa, se)
    }

    /// This camera's view direction and field of view, looking at the centre of `points`' bounding
    /// box from the smallest distance at which every point projects inside the central `fill`
    /// fraction of a viewport of `aspect` (width / height).
    pub fn framed(&self, points: &[Vec3], aspect: f32, fill: f32) -> Self {
        let Some(first) = points.first() else {
            return *self;
        };
        let (lo, hi) = points.iter().fold((*first, *first), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
        let mut cam = Self { target: (lo + hi) * 0.5, ..*self };
        let fits = |cam: &Self| {
            let m = cam.clip_from_world(aspect);
            points.iter().all(|p| {
                let c = m * p.extend(1.0);
                c.w > 0.02 && (c.x / c.w).abs() <= fill && (c.y / c.w).abs() <= fill
            })
        };
        let (mut near, mut far) = (0.05f32, 40.0f32);
        cam.distance_m = far;
        if !fits(&cam) {
            return cam;
        }
        for _ in 0..40 {
            let mid = 0.5 * (near + far);
            cam.distance_m = mid;
            if fits(&cam) {
                far = mid;
            } else {
                near = mid;
            }
        }
        cam.distance_m = far;
        cam
    }

    /// `clip_from_world` for a viewport aspect ratio (width / height), wgpu depth range 0..1.
    pub fn clip_from_world(&self, aspect: f32) -> Mat4 {
        let view_from_world = glam::camera::rh::view::look_at_mat4(self.eye(), self.target, Vec3::Z);
        // wgpu's clip space is DirectX-like: z in [0, 1], y up.
        let clip_from_view = glam::camera::rh::proj::directx::perspective(self.fov_y_rad, aspect.max(0.1), 0.01, 60.0);
        clip_from_view * view_from_world
    }
}

/// Geometry of the IP02 cart with the long pendulum.
#[derive(Clone, Copy, Debug)]
pub struct CartpoleGeometry {
    /// Pendulum full length (m).
    pub pendulum_length_m: f32,
    /// Half the usable track length (m).
    pub track_half_length_m: f32,
}

/// Height of the pendulum pivot above the track (m).
pub const CART_PIVOT_HEIGHT_M: f32 = 0.04;

/// World position of the cart's pendulum pivot at cart position `x`.
///
/// World frame for the cart: the track runs along `x`, `z` up, the viewer looks along `+y`.
pub fn cartpole_pivot(x: f32) -> Vec3 {
    Vec3::new(x, 0.0, CART_PIVOT_HEIGHT_M)
}

/// World position of the pendulum's free end: `α = 0` up, positive `α` counter-clockwise as seen
/// by the viewer (the top moves towards `−x`), matching the model's centre of mass at
/// `(x − l sin α, l cos α)`.
pub fn cartpole_pendulum_end(geom: &CartpoleGeometry, x: f32, alpha: f32) -> Vec3 {
    cartpole_pivot(x) + geom.pendulum_length_m * Vec3::new(-alpha.sin(), 0.0, alpha.cos())
}

/// Distance of the end stops' inner faces beyond the usable track half length (m).
const CART_STOP_OFFSET_M: f32 = 0.04;

/// Height of the floor under the track (m, world `z`): just below the hanging pendulum's reach.
pub const CARTPOLE_FLOOR_Z: f32 = -0.66;

/// The Cartpole at `(x, alpha)`: the IP02 track (aluminium extrusion, rack, guide shaft, end
/// stops), the cart with its motor, the pendulum hanging in front, shadows on the floor below.
pub fn cartpole_mesh(geom: &CartpoleGeometry, x: f32, alpha: f32) -> Mesh {
    let mut m = Mesh::with_capacity(4096);
    let half = geom.track_half_length_m;
    let ends = half + CART_STOP_OFFSET_M + 0.03;
    m.oriented_box(
        Vec3::new(0.0, 0.0, CARTPOLE_FLOOR_Z - 0.0025),
        Mat3::IDENTITY,
        Vec3::new(ends + 0.9, 0.9, 0.0025),
        palette::FLOOR,
    );
    // The track's mounting plate behind the cart.
    m.oriented_box(Vec3::new(0.0, 0.09, -0.03), Mat3::IDENTITY, Vec3::new(ends, 0.02, 0.012), palette::HUB);
    m.oriented_box(Vec3::new(0.0, 0.045, -0.01), Mat3::IDENTITY, Vec3::new(ends, 0.035, 0.01), palette::ALUMINIUM);
    m.oriented_box(
        Vec3::new(0.0, 0.055, 0.003),
        Mat3::IDENTITY,
        Vec3::new(half + CART_STOP_OFFSET_M, 0.004, 0.003),
        palette::STEEL,
    );
    m.cylinder(Vec3::new(-ends, 0.025, 0.012), Vec3::new(ends, 0.025, 0.012), 0.0045, 12, palette::STEEL);
    for sx in [-1.0, 1.0] {
        let c = Vec3::new(sx * (half + CART_STOP_OFFSET_M + 0.015), 0.04, 0.03);
        m.oriented_box(c, Mat3::IDENTITY, Vec3::new(0.015, 0.045, 0.035), palette::LIMIT);
    }
    let start = m.vertices.len();
    cartpole_links(&mut m, geom, x, alpha, 1.0);
    m.cast_shadow(start, CARTPOLE_FLOOR_Z, 0.35);
    m
}

/// The moving parts of the Cartpole (cart with motor and encoders, pendulum), with opacity `opacity`.
pub fn cartpole_links(m: &mut Mesh, geom: &CartpoleGeometry, x: f32, alpha: f32, opacity: f32) {
    let a = |c: [f32; 4]| [c[0], c[1], c[2], c[3] * opacity];
    m.oriented_box(Vec3::new(x, 0.045, 0.04), Mat3::IDENTITY, Vec3::new(0.065, 0.05, 0.03), a(palette::DARK));
    // The motor standing on the cart, its encoder on top; the pendulum encoder on the front face.
    m.cylinder(Vec3::new(x + 0.02, 0.05, 0.07), Vec3::new(x + 0.02, 0.05, 0.15), 0.021, 18, a(palette::ALUMINIUM));
    m.cylinder(Vec3::new(x + 0.02, 0.05, 0.15), Vec3::new(x + 0.02, 0.05, 0.168), 0.019, 18, a(palette::DARK));
    let axle = cartpole_pivot(x);
    m.cylinder(axle + Vec3::new(0.0, 0.0, 0.0), axle - Vec3::new(0.0, 0.02, 0.0), 0.014, 18, a(palette::HUB));
    m.cylinder(axle - Vec3::new(0.0, 0.02, 0.0), axle - Vec3::new(0.0, 0.04, 0.0), 0.005, 10, a(palette::STEEL));
    let pivot = axle - Vec3::new(0.0, 0.035, 0.0);
    m.cylinder(pivot, pivot + (cartpole_pendulum_end(geom, x, alpha) - axle), 0.008, 12, a(palette::PENDULUM));
}

impl OrbitCamera {
    /// The default view of the Cartpole: from the front, slightly above.
    pub fn cartpole() -> Self {
        Self {
            target: Vec3::new(0.0, 0.0, -0.08),
            distance_m: 1.75,
            azimuth_rad: -core::f32::consts::FRAC_PI_2 + 0.25,
            elevation_rad: 0.15,
            fov_y_rad: 0.75,
        }
    }

    /// Turn the camera by a pointer drag of `(dx, dy)` CSS pixels.
    pub fn orbit_by_pixels(&mut self, dx: f32, dy: f32) {
        self.azimuth_rad -= dx * 0.008;
        self.elevation_rad = (self.elevation_rad + dy * 0.006).clamp(-0.2, 1.45);
    }

    /// Zoom by a wheel delta (positive = away).
    pub fn zoom_by(&mut self, wheel_delta: f32) {
        self.zoom_by_factor((wheel_delta * 0.0015).clamp(-0.5, 0.5).exp());
    }

    /// Multiply the distance by `factor` (> 1 = away), within 0.15 … 12 m.
    pub fn zoom_by_factor(&mut self, factor: f32) {
        if factor.is_finite() && factor > 0.0 {
            self.distance_m = (self.distance_m * factor).clamp(0.15, 12.0);
        }
    }

    /// Project a world point to viewport pixels `(x right, y down)` for a viewport of `w × h`.
    pub fn project(&self, p: Vec3, w: f32, h: f32) -> Option<[f32; 2]> {
        let clip = self.clip_from_world(w / h.max(1.0)) * p.extend(1.0);
        if clip.w <= 1e-6 {
            return None;
        }
        let ndc = clip.truncate() / clip.w;
        Some([(ndc.x * 0.5 + 0.5) * w, (0.5 - ndc.y * 0.5) * h])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    lab_testkit::lab_test! {
        fn furuta_pendulum_points_up_at_zero_and_down_at_pi() {
            let g = FurutaGeometry { arm_length_m: 0.085, pendulum_length_m: 0.129 };
            let tip = furuta_arm_tip(&g, 0.3);
            let up = furuta_pendulum_end(&g, 0.3, 0.0) - tip;
            let down = furuta_pendulum_end(&g, 0.3, core::f32::consts::PI) - tip;
            assert!((up - Vec3::new(0.0, 0.0, 0.129)).length() < 1e-6);
            assert!((down + Vec3::new(0.0, 0.0, 0.129)).length() < 1e-5);
        }

        fn cartpole_pendulum_matches_the_model_kinematics() {
            // The model puts the centre of mass at (x − l sin α, l cos α); the drawing must agree.
            let g = CartpoleGeometry { pendulum_length_m: 0.6413, track_half_length_m: 0.407 };
            let (x, a) = (0.1f32, 0.4f32);
            let d = cartpole_pendulum_end(&g, x, a) - cartpole_pivot(x);
            assert!((d.x - (-0.6413 * a.sin())).abs() < 1e-6 && (d.z - 0.6413 * a.cos()).abs() < 1e-6);
        }

        fn dragging_towards_a_point_gives_the_angle_that_points_there() {
            let g = Geometry::Cartpole(CartpoleGeometry { pendulum_length_m: 0.6413, track_half_length_m: 0.407 });
            let cam = g.default_camera();
            let (w, h) = (800.0, 600.0);
            for target in [0.3f64, -1.2, 2.5] {
                let (pivot, _) = g.pendulum_segment([0.05, 0.0]);
                let (_, up) = g.pendulum_segment([0.05, 0.0]);
                let (_, quarter) = g.pendulum_segment([0.05, core::f64::consts::FRAC_PI_2]);
                let (_, end) = g.pendulum_segment([0.05, target]);
                let p = |v| cam.project(v, w, h).unwrap();
                let alpha = angle_towards(p(end), p(pivot), p(up), p(quarter)).unwrap();
                // Perspective makes the projected circle slightly non-affine: exact only face-on.
                assert!((alpha - target).abs() < 0.1, "{alpha} vs {target}");
            }
        }

        fn framing_keeps_the_pendulum_tip_inside_the_view_at_any_angle_and_aspect() {
            let systems = [
                Geometry::Furuta(FurutaGeometry { arm_length_m: 0.085, pendulum_length_m: 0.129 }),
                Geometry::Cartpole(CartpoleGeometry { pendulum_length_m: 0.6413, track_half_length_m: 0.407 }),
            ];
            // 1280 × 800 desktop, 768 × 1024 tablet, 390 × 844 phone views, and a letterbox.
            for aspect in [2.9f32, 2.2, 1.3, 1.0, 0.75, 3.6] {
                for g in &systems {
                    let cam = g.framed_camera(&g.default_camera(), aspect);
                    let (w, h) = (400.0 * aspect, 400.0);
                    for active in [-0.4f64, 0.0, 0.3, 2.0] {
                        for alpha in [0.0f64, core::f64::consts::PI, 1.57, -1.57, 0.7, -2.6] {
                            let q = [if matches!(g, Geometry::Cartpole(_)) { active.clamp(-0.4, 0.4) } else { active }, alpha];
                            let (_, tip) = g.pendulum_segment(q);
                            let p = cam.project(tip, w, h).unwrap();
                            assert!(
                                p[0] >= 0.0 && p[0] <= w && p[1] >= 0.0 && p[1] <= h,
                                "{g:?} aspect {aspect} q {q:?}: tip at {p:?} outside {w} × {h}"
                            );
                        }
                    }
                }
            }
        }

        fn framing_is_tight_not_just_far_away() {
            // The bounding points fill the view to within the margin on at least one axis.
            let g = Geometry::Cartpole(CartpoleGeometry { pendulum_length_m: 0.6413, track_half_length_m: 0.407 });
            let cam = g.framed_camera(&g.default_camera(), 1.6);
            let m = cam.clip_from_world(1.6);
            let extent = g.reach_points().iter().map(|p| {
                let c = m * p.extend(1.0);
                (c.x / c.w).abs().max((c.y / c.w).abs())
            }).fold(0.0f32, f32::max);
            assert!(extent > 0.85 && extent <= 0.9 + 1e-4, "{extent}");
        }

        fn segment_distance_is_euclidean() {
            assert!((distance_to_segment([0.0, 1.0], [-1.0, 0.0], [1.0, 0.0]) - 1.0).abs() < 1e-6);
            assert!((distance_to_segment([3.0, 4.0], [0.0, 0.0], [0.0, 0.0]) - 5.0).abs() < 1e-6);
        }

        fn projection_puts_the_target_at_the_viewport_centre() {
            let c = OrbitCamera::default();
            let p = c.project(c.target, 800.0, 600.0).unwrap();
            assert!((p[0] - 400.0).abs() < 0.01 && (p[1] - 300.0).abs() < 0.01, "{p:?}");
        }
    }
}
