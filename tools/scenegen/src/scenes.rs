//! The project's scenes. Each is documented in assets/README.md; keep the two in step.
//!
//! Conventions: meters, +Y up, the floor at y = 0. Light intensities are in
//! glTF units (lux for the sun, candela for local lights) and sized so that a
//! sunlit surface and a surface under a local light receive a few lux each.

use std::f32::consts::TAU;

use glam::Vec3;

use crate::glb::{Builder, Geometry, Place};
use crate::sculpts;
use crate::shapes::{cuboid, cylinder, plane, uv_sphere, Lcg, Shape};
use crate::trees;

const PLANE: Geometry = ("plane", plane);
const CUBE: Geometry = ("cube", cuboid);
const SPHERE: Geometry = ("sphere", || uv_sphere(32, 16));
const CYLINDER: Geometry = ("cylinder", || cylinder(24));

/// The real sun's angular radius, radians.
const SUN_ANGULAR_RADIUS: f32 = 0.00465;
const SUN_RGB: [f32; 3] = [1.0, 0.96, 0.9];

/// The direction sunlight travels for a sun at `elevation` above the horizon
/// and `azimuth` (both in degrees; azimuth 0 is +X, 90 is +Z).
pub fn sun_travel(elevation: f32, azimuth: f32) -> Vec3 {
    let (e, a) = (elevation.to_radians(), azimuth.to_radians());
    -Vec3::new(e.cos() * a.cos(), e.sin(), e.cos() * a.sin())
}

/// Sun position of `bench` and `demo`; the sky map's sun disk sits here too.
pub const MAIN_SUN: (f32, f32) = (40.0, -35.0);

/// The sun of `bench`, `demo` and `forest`: [`MAIN_SUN`], 3 lux, the real sun's size.
fn main_sun(b: &mut Builder) {
    b.sun(
        "sun",
        sun_travel(MAIN_SUN.0, MAIN_SUN.1),
        SUN_RGB,
        3.0,
        SUN_ANGULAR_RADIUS,
    );
}

fn v(x: f32, y: f32, z: f32) -> Vec3 {
    Vec3::new(x, y, z)
}

/// A box with its footprint centred on (x, z), bottom at `y`, of size `size`, turned `yaw`.
fn block(b: &mut Builder, name: &str, material: usize, at: Vec3, size: Vec3, yaw: f32) {
    b.object(name, CUBE, material, Place::new(at, size, yaw));
}

/// A box spanning the two corners.
fn span(b: &mut Builder, name: &str, material: usize, lo: Vec3, hi: Vec3) {
    let size = hi - lo;
    let at = v((lo.x + hi.x) * 0.5, lo.y, (lo.z + hi.z) * 0.5);
    block(b, name, material, at, size, 0.0);
}

fn sphere(b: &mut Builder, name: &str, material: usize, centre: Vec3, radius: f32) {
    b.object(
        name,
        SPHERE,
        material,
        Place::new(centre, Vec3::splat(radius), 0.0),
    );
}

fn pillar(b: &mut Builder, name: &str, material: usize, foot: Vec3, radius: f32, height: f32) {
    b.object(
        name,
        CYLINDER,
        material,
        Place::new(foot, v(radius, height, radius), 0.0),
    );
}

fn ground(b: &mut Builder, material: usize, size_x: f32, size_z: f32) {
    b.object(
        "ground",
        PLANE,
        material,
        Place::new(Vec3::ZERO, v(size_x, 1.0, size_z), 0.0),
    );
}

/// Shadow and contact test bed.
pub fn bench() -> Vec<u8> {
    let mut b = Builder::default();
    let ground_m = b.material("ground", [0.5, 0.5, 0.47]);
    let red = b.material("red", [0.8, 0.12, 0.1]);
    let green = b.material("green", [0.2, 0.6, 0.22]);
    let blue = b.material("blue", [0.14, 0.28, 0.75]);
    let yellow = b.material("yellow", [0.85, 0.7, 0.18]);
    let white = b.material("white", [0.85, 0.85, 0.82]);
    let purple = b.material("purple", [0.5, 0.22, 0.6]);
    let orange = b.material("orange", [0.9, 0.42, 0.08]);

    ground(&mut b, ground_m, 40.0, 40.0);
    block(
        &mut b,
        "red box",
        red,
        v(-4.0, 0.0, -2.0),
        v(2.0, 2.0, 2.0),
        0.3,
    );
    block(
        &mut b,
        "blue tower",
        blue,
        v(3.0, 0.0, -4.0),
        v(1.0, 3.0, 1.0),
        0.0,
    );
    block(
        &mut b,
        "green bench",
        green,
        v(-1.0, 0.0, 4.0),
        v(1.5, 0.75, 3.0),
        -0.5,
    );
    for (i, (x, z)) in [(5.0, 3.0), (5.6, 3.1), (5.3, 3.6), (5.3, 3.3)]
        .iter()
        .enumerate()
    {
        let y = if i == 3 { 0.5 } else { 0.0 };
        block(
            &mut b,
            &format!("small cube {i}"),
            purple,
            v(*x, y, *z),
            Vec3::splat(0.5),
            0.2 * i as f32,
        );
    }
    // Resting contacts: on the floor, and one object on another.
    sphere(&mut b, "white sphere", white, v(0.0, 1.0, 0.0), 1.0);
    sphere(&mut b, "yellow ball", yellow, v(2.5, 0.5, 1.5), 0.5);
    sphere(&mut b, "ball on box", orange, v(-4.0, 2.3, -2.0), 0.3);
    // Thin casters: their shadows are a few texels wide.
    for i in 0..5 {
        pillar(
            &mut b,
            &format!("thin pillar {i}"),
            white,
            v(-8.0 + i as f32, 0.0, 5.0),
            0.05,
            3.0,
        );
    }
    pillar(&mut b, "pole", white, v(7.0, 0.0, -3.0), 0.1, 4.0);
    // Overhang: a slab on four posts, with a ball in its shadow.
    let (cx, cz) = (6.0, -9.0);
    block(
        &mut b,
        "overhang slab",
        white,
        v(cx, 2.0, cz),
        v(4.0, 0.2, 3.0),
        0.0,
    );
    for (i, (dx, dz)) in [(-1.8, -1.3), (1.8, -1.3), (-1.8, 1.3), (1.8, 1.3)]
        .iter()
        .enumerate()
    {
        block(
            &mut b,
            &format!("post {i}"),
            white,
            v(cx + dx, 0.0, cz + dz),
            v(0.2, 2.0, 0.2),
            0.0,
        );
    }
    sphere(&mut b, "ball under slab", red, v(cx, 0.4, cz), 0.4);

    main_sun(&mut b);
    b.camera(
        "overview",
        v(14.0, 10.0, 14.0),
        v(0.0, 0.5, -1.0),
        0.8,
        200.0,
    );
    b.camera("low", v(11.0, 1.2, 8.0), v(-2.0, 0.8, -3.0), 0.7, 200.0);
    b.finish("bench")
}

/// A closed room lit by one bulb.
pub fn room() -> Vec<u8> {
    let mut b = Builder::default();
    let floor = b.material("floor", [0.45, 0.32, 0.2]);
    let wall = b.material("wall", [0.8, 0.78, 0.72]);
    let ceiling = b.material("ceiling", [0.9, 0.9, 0.9]);
    let wood = b.material("wood", [0.55, 0.35, 0.18]);
    let chair = b.material("chair", [0.2, 0.35, 0.6]);
    let shelf = b.material("shelf", [0.3, 0.3, 0.32]);
    let book = b.material("book", [0.75, 0.2, 0.15]);
    let ball = b.material("ball", [0.2, 0.65, 0.3]);

    // Interior: x in -3..3, z in -2.5..2.5, y in 0..3; shell 0.2 m thick.
    let t = 0.2;
    span(
        &mut b,
        "floor",
        floor,
        v(-3.0 - t, -t, -2.5 - t),
        v(3.0 + t, 0.0, 2.5 + t),
    );
    span(
        &mut b,
        "ceiling",
        ceiling,
        v(-3.0 - t, 3.0, -2.5 - t),
        v(3.0 + t, 3.0 + t, 2.5 + t),
    );
    span(
        &mut b,
        "wall -x",
        wall,
        v(-3.0 - t, 0.0, -2.5 - t),
        v(-3.0, 3.0, 2.5 + t),
    );
    span(
        &mut b,
        "wall +x",
        wall,
        v(3.0, 0.0, -2.5 - t),
        v(3.0 + t, 3.0, 2.5 + t),
    );
    span(
        &mut b,
        "wall -z",
        wall,
        v(-3.0, 0.0, -2.5 - t),
        v(3.0, 3.0, -2.5),
    );
    span(
        &mut b,
        "wall +z",
        wall,
        v(-3.0, 0.0, 2.5),
        v(3.0, 3.0, 2.5 + t),
    );

    // Table: top and four legs.
    let (tx, tz) = (0.5, 0.0);
    block(
        &mut b,
        "table top",
        wood,
        v(tx, 0.72, tz),
        v(1.6, 0.05, 0.9),
        0.0,
    );
    for (i, (dx, dz)) in [(-0.72, -0.37), (0.72, -0.37), (-0.72, 0.37), (0.72, 0.37)]
        .iter()
        .enumerate()
    {
        block(
            &mut b,
            &format!("table leg {i}"),
            wood,
            v(tx + dx, 0.0, tz + dz),
            v(0.06, 0.72, 0.06),
            0.0,
        );
    }
    // Two chairs facing the table from either side.
    for (i, (cz, back_dz)) in [(-0.85, -0.2), (0.85, 0.2)].iter().enumerate() {
        let cx = tx;
        block(
            &mut b,
            &format!("chair {i} seat"),
            chair,
            v(cx, 0.43, *cz),
            v(0.45, 0.04, 0.45),
            0.0,
        );
        for (k, (dx, dz)) in [(-0.2, -0.2), (0.2, -0.2), (-0.2, 0.2), (0.2, 0.2)]
            .iter()
            .enumerate()
        {
            block(
                &mut b,
                &format!("chair {i} leg {k}"),
                chair,
                v(cx + dx, 0.0, cz + dz),
                v(0.04, 0.43, 0.04),
                0.0,
            );
        }
        block(
            &mut b,
            &format!("chair {i} back"),
            chair,
            v(cx, 0.47, cz + back_dz),
            v(0.45, 0.5, 0.04),
            0.0,
        );
    }
    // Shelf against the -x wall: two sides, five boards, a few books.
    let (sx, sz) = (-2.85, -1.2);
    for (i, dz) in [-0.5, 0.5].iter().enumerate() {
        block(
            &mut b,
            &format!("shelf side {i}"),
            shelf,
            v(sx, 0.0, sz + dz),
            v(0.3, 1.8, 0.03),
            0.0,
        );
    }
    for (i, y) in [0.1, 0.55, 1.0, 1.45, 1.77].iter().enumerate() {
        block(
            &mut b,
            &format!("shelf board {i}"),
            shelf,
            v(sx, *y, sz),
            v(0.3, 0.03, 0.97),
            0.0,
        );
    }
    for i in 0..6 {
        let z = sz - 0.4 + 0.09 * i as f32;
        let h = 0.22 + 0.03 * (i % 3) as f32;
        block(
            &mut b,
            &format!("book {i}"),
            book,
            v(sx + 0.02, 0.58, z),
            v(0.2, h, 0.06),
            0.0,
        );
    }
    // Something in the far corner, and a ball on the floor.
    block(
        &mut b,
        "corner crate",
        wood,
        v(2.6, 0.0, -2.1),
        v(0.7, 0.6, 0.7),
        0.0,
    );
    sphere(&mut b, "ball", ball, v(-1.6, 0.25, 0.5), 0.25);

    b.point(
        "bulb",
        v(0.3, 2.6, 0.2),
        [1.0, 0.88, 0.72],
        20.0,
        12.0,
        0.05,
    );
    b.camera("corner", v(2.4, 1.6, 2.0), v(-3.0, 0.3, -2.5), 1.0, 20.0);
    b.camera("table", v(-2.4, 1.5, 2.1), v(0.5, 0.6, 0.0), 0.9, 20.0);
    b.finish("room")
}

/// Radius of the street lamps' bulbs, meters.
const LAMP_BULB_RADIUS: f32 = 0.12;

/// A 200 m street at low sun, with street lamps.
pub fn street() -> Vec<u8> {
    let mut b = Builder::default();
    let ground_m = b.material("ground", [0.35, 0.35, 0.33]);
    let road = b.material("road", [0.12, 0.12, 0.13]);
    let kerb = b.material("sidewalk", [0.55, 0.53, 0.5]);
    let facades = [
        b.material("facade ochre", [0.75, 0.55, 0.3]),
        b.material("facade brick", [0.6, 0.25, 0.18]),
        b.material("facade grey", [0.6, 0.6, 0.62]),
        b.material("facade cream", [0.85, 0.8, 0.65]),
        b.material("facade teal", [0.2, 0.45, 0.45]),
    ];
    let metal = b.material("lamp metal", [0.25, 0.25, 0.27]);

    ground(&mut b, ground_m, 80.0, 240.0);
    span(
        &mut b,
        "road",
        road,
        v(-6.0, 0.0, -110.0),
        v(6.0, 0.02, 110.0),
    );
    span(
        &mut b,
        "sidewalk west",
        kerb,
        v(-9.0, 0.0, -110.0),
        v(-6.0, 0.15, 110.0),
    );
    span(
        &mut b,
        "sidewalk east",
        kerb,
        v(6.0, 0.0, -110.0),
        v(9.0, 0.15, 110.0),
    );

    let mut rng = Lcg(0x5EED_2024);
    for (side, sign) in [("west", -1.0f32), ("east", 1.0)] {
        let mut z = -100.0f32;
        let mut i = 0;
        while z < 100.0 {
            let width = rng.range(8.0, 20.0).min(100.0 - z);
            if width < 3.0 {
                break;
            }
            let depth = rng.range(10.0, 16.0);
            let height = rng.range(8.0, 30.0);
            let colour = facades[(rng.next() * facades.len() as f32) as usize % facades.len()];
            let x_near = 9.0 + rng.range(0.0, 1.0);
            let x_centre = sign * (x_near + depth * 0.5);
            block(
                &mut b,
                &format!("building {side} {i}"),
                colour,
                v(x_centre, 0.0, z + width * 0.5),
                v(depth, height, width),
                0.0,
            );
            z += width + rng.range(0.0, 2.0);
            i += 1;
        }
    }

    // Lamps every 20 m on both sides: pole, arm over the road, head, spot aimed down.
    for (side, sign) in [("west", -1.0f32), ("east", 1.0)] {
        for k in 0..10 {
            let z = -90.0 + 20.0 * k as f32;
            let name = format!("lamp {side} {k}");
            pillar(
                &mut b,
                &format!("{name} pole"),
                metal,
                v(sign * 6.6, 0.15, z),
                0.08,
                5.9,
            );
            let (x0, x1) = (sign * 5.0, sign * 6.6);
            span(
                &mut b,
                &format!("{name} arm"),
                metal,
                v(x0.min(x1), 5.95, z - 0.05),
                v(x0.max(x1), 6.05, z + 0.05),
            );
            // The bulb (radius LAMP_BULB_RADIUS) hangs just clear of the
            // head: an emitter reaching into its housing would be partly
            // hidden by it, which no shadow map can show (issue 16).
            let head_bottom = 5.85;
            block(
                &mut b,
                &format!("{name} head"),
                metal,
                v(sign * 5.1, head_bottom, z),
                v(0.5, 0.15, 0.3),
                0.0,
            );
            b.spot(
                &name,
                v(sign * 5.1, head_bottom - LAMP_BULB_RADIUS - 0.01, z),
                Vec3::NEG_Y,
                [1.0, 0.82, 0.55],
                60.0,
                25.0,
                (0.5, 0.9),
                LAMP_BULB_RADIUS,
            );
        }
    }

    b.sun(
        "low sun",
        sun_travel(12.0, -95.0),
        [1.0, 0.85, 0.7],
        3.0,
        SUN_ANGULAR_RADIUS,
    );
    b.camera(
        "street level",
        v(0.0, 1.7, -98.0),
        v(0.0, 3.0, 0.0),
        0.7,
        400.0,
    );
    b.camera(
        "elevated",
        v(0.0, 35.0, -118.0),
        v(0.0, 0.0, -30.0),
        0.8,
        400.0,
    );
    b.finish("street")
}

/// Ambient-occlusion test bed: steps, inside corners, contacts and a narrow slot.
pub fn crevices() -> Vec<u8> {
    let mut b = Builder::default();
    let ground_m = b.material("ground", [0.7, 0.7, 0.68]);
    let stone = b.material("stone", [0.65, 0.6, 0.52]);
    let wall = b.material("wall", [0.8, 0.8, 0.78]);
    let red = b.material("red", [0.75, 0.15, 0.12]);
    let blue = b.material("blue", [0.15, 0.3, 0.7]);
    let white = b.material("white", [0.85, 0.85, 0.85]);

    ground(&mut b, ground_m, 16.0, 16.0);
    // Five steps of 0.2 m rise and 0.3 m run, each a box from the floor up.
    for i in 0..5 {
        let z0 = -1.0 + 0.3 * i as f32;
        span(
            &mut b,
            &format!("step {i}"),
            stone,
            v(-6.0, 0.0, z0),
            v(-4.0, 0.2 * (i + 1) as f32, 0.5),
        );
    }
    // Two walls meeting at a right angle on the floor: a three-plane inside corner.
    span(
        &mut b,
        "back wall",
        wall,
        v(-1.2, 0.0, -6.0),
        v(4.0, 2.5, -5.8),
    );
    span(
        &mut b,
        "side wall",
        wall,
        v(-1.2, 0.0, -5.8),
        v(-1.0, 2.5, -2.0),
    );
    // A box pushed against the back wall, and a small ball in the corner.
    span(
        &mut b,
        "box against wall",
        red,
        v(1.0, 0.0, -5.8),
        v(2.0, 1.0, -4.8),
    );
    sphere(&mut b, "ball in corner", white, v(-0.7, 0.3, -5.5), 0.3);
    // A sphere resting on the floor.
    sphere(&mut b, "sphere on floor", white, v(3.5, 0.75, 2.0), 0.75);
    // A 5 cm slot between two blocks.
    span(
        &mut b,
        "slot block a",
        blue,
        v(-3.0, 0.0, 3.0),
        v(-1.0, 1.5, 4.0),
    );
    span(
        &mut b,
        "slot block b",
        blue,
        v(-3.0, 0.0, 4.05),
        v(-1.0, 1.5, 5.05),
    );

    b.sun(
        "sun",
        sun_travel(55.0, -20.0),
        SUN_RGB,
        3.0,
        SUN_ANGULAR_RADIUS,
    );
    b.camera("overview", v(6.0, 5.0, 7.0), v(-1.0, 0.5, -2.0), 0.9, 100.0);
    b.camera("corner", v(1.5, 1.6, -2.5), v(-1.0, 0.3, -5.8), 0.9, 100.0);
    b.finish("crevices")
}

/// The README's scene: small and quick to load.
pub fn demo() -> Vec<u8> {
    let mut b = Builder::default();
    let ground_m = b.material("ground", [0.55, 0.55, 0.52]);
    let red = b.material("red", [0.8, 0.12, 0.1]);
    let green = b.material("green", [0.2, 0.6, 0.22]);
    let blue = b.material("blue", [0.14, 0.28, 0.75]);
    let white = b.material("white", [0.85, 0.85, 0.82]);
    const SMALL_SPHERE: Geometry = ("small sphere", || -> Shape { uv_sphere(24, 12) });

    ground(&mut b, ground_m, 12.0, 12.0);
    block(
        &mut b,
        "red box",
        red,
        v(-2.4, 0.0, -0.8),
        v(1.5, 1.5, 1.5),
        0.4,
    );
    block(
        &mut b,
        "green box",
        green,
        v(2.0, 0.0, -2.0),
        v(1.0, 2.2, 1.0),
        -0.2,
    );
    block(
        &mut b,
        "blue box",
        blue,
        v(-0.6, 0.0, 2.0),
        v(1.6, 0.6, 0.9),
        0.9,
    );
    b.object(
        "sphere",
        SMALL_SPHERE,
        white,
        Place::new(v(0.9, 0.8, 0.5), Vec3::splat(0.8), 0.0),
    );

    main_sun(&mut b);
    b.camera("main", v(6.0, 4.5, 7.0), v(0.0, 0.6, 0.0), 0.75, 60.0);
    b.finish("demo")
}

/// Lights in each direction of `plaza`'s grid (16 × 16 = 256 lights).
const PLAZA_GRID: usize = 16;
/// Spacing of `plaza`'s lights, meters.
const PLAZA_SPACING: f32 = 4.5;

/// Many lights, each reaching a small part of the view: 256 shadowed local
/// lights (three spots to every point light) over a square of low posts,
/// for the light-count scaling chart (issue 18).
pub fn plaza() -> Vec<u8> {
    let mut b = Builder::default();
    let paving = b.material("paving", [0.5, 0.48, 0.45]);
    let stone = b.material("stone", [0.62, 0.6, 0.55]);
    let bronze = b.material("bronze", [0.45, 0.3, 0.15]);
    let warm = [1.0, 0.85, 0.65];
    let cool = [0.7, 0.8, 1.0];
    let half = (PLAZA_GRID as f32 - 1.0) * 0.5 * PLAZA_SPACING;
    ground(&mut b, paving, 2.0 * half + 12.0, 2.0 * half + 12.0);
    for row in 0..PLAZA_GRID {
        for col in 0..PLAZA_GRID {
            let (x, z) = (
                col as f32 * PLAZA_SPACING - half,
                row as f32 * PLAZA_SPACING - half,
            );
            let name = format!("cell {row} {col}");
            // A post beside each light, off its axis so its shadow falls on
            // the paving, and a low block across the cell.
            pillar(
                &mut b,
                &format!("{name} post"),
                bronze,
                v(x + 0.8, 0.0, z + 0.5),
                0.12,
                1.6,
            );
            block(
                &mut b,
                &format!("{name} block"),
                stone,
                v(x - 0.9, 0.0, z - 0.7),
                v(1.2, 0.45, 0.5),
                (row * PLAZA_GRID + col) as f32 * 0.37,
            );
            if (row + col) % 4 == 0 {
                b.point(&name, v(x, 2.2, z), cool, 6.0, 4.5, 0.05);
            } else {
                b.spot(
                    &name,
                    v(x, 3.2, z),
                    Vec3::NEG_Y,
                    warm,
                    18.0,
                    6.0,
                    (0.45, 0.75),
                    0.06,
                );
            }
        }
    }
    b.camera(
        "overview",
        v(0.0, 14.0, -half - 14.0),
        v(0.0, 0.0, -4.0),
        0.8,
        200.0,
    );
    b.camera(
        "walk",
        v(0.0, 1.7, -half - 2.0),
        v(0.0, 1.0, 0.0),
        0.9,
        200.0,
    );
    b.finish("plaza")
}

const SAPLING_BARK: Geometry = ("sapling bark", || trees::bark(&trees::SAPLING));
const SAPLING_CROWN: Geometry = ("sapling crown", || trees::crown(&trees::SAPLING));
const SHRUB_BARK: Geometry = ("shrub bark", || trees::bark(&trees::SHRUB));
const SHRUB_CROWN: Geometry = ("shrub crown", || trees::crown(&trees::SHRUB));
const BROADLEAF_BARK: Geometry = ("broadleaf bark", || trees::bark(&trees::BROADLEAF));
const BROADLEAF_CROWN: Geometry = ("broadleaf crown", || trees::crown(&trees::BROADLEAF));
const TALL_BARK: Geometry = ("tall bark", || trees::bark(&trees::TALL));
const TALL_CROWN: Geometry = ("tall crown", || trees::crown(&trees::TALL));

/// Side of `forest`'s terrain, meters.
const FOREST_SIZE: f32 = 160.0;
/// Spacing of `forest`'s tree grid, meters (each tree jittered within its cell).
const FOREST_SPACING: f32 = 7.0;
/// Radius of the clearing around `forest`'s `clearing` camera, meters.
const FOREST_CLEARING: f32 = 9.0;
/// Where `forest`'s `clearing` camera stands (x, z).
const FOREST_CLEARING_AT: (f32, f32) = (-8.0, -40.0);

/// The materials of the vegetation scenes: bark, and leaves cut out of
/// their cards by the leaf texture's alpha.
struct Vegetation {
    bark: usize,
    leaves: usize,
}

impl Vegetation {
    fn new(b: &mut Builder) -> anyhow::Result<Vegetation> {
        let texture = b.png_texture("leaf twig", &trees::leaf_png()?);
        Ok(Vegetation {
            bark: b.material("bark", [0.28, 0.2, 0.13]),
            // Near white: the texture carries the green.
            leaves: b.masked_material("leaves", [0.9, 0.95, 0.85], texture, 0.5),
        })
    }

    fn place(
        &self,
        b: &mut Builder,
        name: &str,
        (model, bark, crown): (&str, Geometry, Geometry),
        place: Place,
    ) {
        b.model(
            name,
            model,
            &[(bark, self.bark), (crown, self.leaves)],
            place,
        );
    }
}

type Plant = (&'static str, Geometry, Geometry);
const SAPLING_PLANT: Plant = ("sapling", SAPLING_BARK, SAPLING_CROWN);
const SHRUB_PLANT: Plant = ("shrub", SHRUB_BARK, SHRUB_CROWN);
const BROADLEAF_PLANT: Plant = ("broadleaf", BROADLEAF_BARK, BROADLEAF_CROWN);
const TALL_PLANT: Plant = ("tall tree", TALL_BARK, TALL_CROWN);

/// Alpha-tested foliage, small: two saplings and three shrubs whose leaves
/// are cards cut out by a leaf texture, on a plain ground under a high sun.
pub fn foliage() -> anyhow::Result<Vec<u8>> {
    let mut b = Builder::default();
    let ground_m = b.material("ground", [0.45, 0.42, 0.35]);
    let plants = Vegetation::new(&mut b)?;
    ground(&mut b, ground_m, 24.0, 24.0);
    for (i, (x, z, yaw)) in [(-2.0, 0.5, 0.0), (2.5, -1.5, 1.9)].iter().enumerate() {
        plants.place(
            &mut b,
            &format!("sapling {i}"),
            SAPLING_PLANT,
            Place::new(v(*x, 0.0, *z), Vec3::ONE, *yaw),
        );
    }
    for (i, (x, z, scale, yaw)) in [
        (0.5, 2.5, 1.0, 0.4),
        (-4.5, -2.5, 0.8, 2.2),
        (4.0, 2.0, 1.2, 4.0),
    ]
    .iter()
    .enumerate()
    {
        plants.place(
            &mut b,
            &format!("shrub {i}"),
            SHRUB_PLANT,
            Place::new(v(*x, 0.0, *z), Vec3::splat(*scale), *yaw),
        );
    }
    b.sun(
        "sun",
        sun_travel(55.0, 30.0),
        SUN_RGB,
        3.0,
        SUN_ANGULAR_RADIUS,
    );
    b.camera("overview", v(2.0, 7.0, -9.0), v(-0.5, 0.5, 1.0), 0.8, 100.0);
    // Under the first sapling's shadow, looking down at the leaf outlines.
    b.camera("shade", v(-5.6, 1.9, 1.6), v(-3.6, 0.0, -0.5), 0.9, 100.0);
    Ok(b.finish("foliage"))
}

/// Over a million triangles from a few meshes: some 400 trees of two kinds
/// and a few hundred shrubs, each instance one node referencing its kind's
/// mesh, on rolling terrain.
pub fn forest() -> anyhow::Result<Vec<u8>> {
    let mut b = Builder::default();
    let ground_m = b.material("forest floor", [0.3, 0.27, 0.18]);
    let plants = Vegetation::new(&mut b)?;
    const TERRAIN: Geometry = ("terrain", || trees::terrain(FOREST_SIZE, 40));
    b.object(
        "terrain",
        TERRAIN,
        ground_m,
        Place::new(Vec3::ZERO, Vec3::ONE, 0.0),
    );

    let mut rng = Lcg(0xF0_2E57);
    let cells = ((FOREST_SIZE - 10.0) / FOREST_SPACING) as i32;
    let half = cells as f32 * FOREST_SPACING * 0.5;
    let (cx, cz) = FOREST_CLEARING_AT;
    let (mut trees_placed, mut shrubs_placed) = (0, 0);
    for row in 0..cells {
        for col in 0..cells {
            let x = col as f32 * FOREST_SPACING - half + rng.range(0.15, 0.85) * FOREST_SPACING;
            let z = row as f32 * FOREST_SPACING - half + rng.range(0.15, 0.85) * FOREST_SPACING;
            let (yaw, scale, kind) = (rng.range(0.0, TAU), rng.range(0.85, 1.15), rng.next());
            let shrub = rng.next() < 0.5;
            if (x - cx).hypot(z - cz) < FOREST_CLEARING {
                continue;
            }
            let plant = if kind < 0.55 {
                BROADLEAF_PLANT
            } else {
                TALL_PLANT
            };
            let foot = v(x, trees::terrain_height(x, z), z);
            plants.place(
                &mut b,
                &format!("tree {trees_placed}"),
                plant,
                Place::new(foot, Vec3::splat(scale), yaw),
            );
            trees_placed += 1;
            if shrub {
                // Half a cell away, where the next tree is not.
                let (sx, sz) = (x + 0.5 * FOREST_SPACING, z + 0.3 * FOREST_SPACING);
                plants.place(
                    &mut b,
                    &format!("shrub {shrubs_placed}"),
                    SHRUB_PLANT,
                    Place::new(
                        v(sx, trees::terrain_height(sx, sz), sz),
                        Vec3::splat(scale),
                        -yaw,
                    ),
                );
                shrubs_placed += 1;
            }
        }
    }

    main_sun(&mut b);
    b.camera(
        "overview",
        v(0.0, 30.0, -FOREST_SIZE * 0.5 - 10.0),
        v(0.0, 0.0, -20.0),
        0.8,
        400.0,
    );
    let eye = v(cx, trees::terrain_height(cx, cz) + 1.7, cz);
    b.camera("clearing", eye, eye + v(0.6, 0.02, 1.0), 0.9, 400.0);
    Ok(b.finish("forest"))
}

/// Side of `gallery`'s floor, meters.
const GALLERY_SIZE: f32 = 24.0;

/// Real meshes at the size of a small scanned-asset scene (issue 17): about
/// 56,000 triangles in six dense meshes (a bust, two boulders, a torus
/// knot, a fluted column and an uneven floor) under one spot light.
pub fn gallery() -> Vec<u8> {
    let mut b = Builder::default();
    let floor_m = b.material("floor", [0.45, 0.42, 0.38]);
    let stone = b.material("stone", [0.62, 0.6, 0.56]);
    let bronze = b.material("bronze", [0.55, 0.36, 0.18]);
    let marble = b.material("marble", [0.82, 0.8, 0.76]);
    const FLOOR: Geometry = ("gallery floor", || trees::terrain(GALLERY_SIZE, 64));
    const BUST: Geometry = ("bust", || sculpts::lumpy_sphere(160, 80, 0xB057, 3.0, 0.12));
    const BOULDER_A: Geometry = ("boulder a", || {
        sculpts::lumpy_sphere(72, 36, 0x80A1, 1.5, 0.25)
    });
    const BOULDER_B: Geometry = ("boulder b", || {
        sculpts::lumpy_sphere(72, 36, 0x80B2, 1.8, 0.22)
    });
    const KNOT: Geometry = ("knot", || sculpts::torus_knot(2, 3, 256, 16, 0.12));
    const COLUMN: Geometry = ("column", || sculpts::fluted_column(20, 80, 24));
    let on_floor = |x: f32, lift: f32, z: f32| v(x, trees::terrain_height(x, z) + lift, z);

    b.object(
        "floor",
        FLOOR,
        floor_m,
        Place::new(Vec3::ZERO, Vec3::ONE, 0.0),
    );
    b.object(
        "bust",
        BUST,
        marble,
        Place::new(on_floor(0.0, 1.5, 0.0), v(0.9, 1.5, 0.9), 0.3),
    );
    b.object(
        "boulder a",
        BOULDER_A,
        stone,
        Place::new(on_floor(-3.5, 0.6, 2.0), v(1.4, 0.9, 1.2), 1.1),
    );
    b.object(
        "boulder b",
        BOULDER_B,
        stone,
        Place::new(on_floor(2.5, 0.4, 3.5), v(0.8, 0.6, 1.0), -0.6),
    );
    b.object(
        "knot",
        KNOT,
        bronze,
        Place::new(on_floor(3.5, 2.2, -1.5), Vec3::splat(1.4), 0.4),
    );
    b.object(
        "column",
        COLUMN,
        marble,
        Place::new(on_floor(-5.0, -0.2, -1.0), v(0.4, 3.6, 0.4), 0.0),
    );

    let light_at = v(5.0, 8.0, 6.0);
    b.spot(
        "spot",
        light_at,
        on_floor(0.0, 0.5, 0.0) - light_at,
        [1.0, 0.95, 0.88],
        150.0,
        30.0,
        (0.45, 0.7),
        0.1,
    );
    b.camera("main", v(7.5, 3.8, 9.5), v(0.0, 1.2, 0.0), 0.8, 60.0);
    b.finish("gallery")
}
