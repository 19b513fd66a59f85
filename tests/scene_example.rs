//! `examples/scene.rs`, run headless as it is (its own device, depth buffer,
//! 4× MSAA, its own teapot pipeline), checked against geometry computed here
//! on the CPU: each marker is classified in front of or behind the teapot by
//! casting the ray through its pixel at the teapot's triangles. Then:
//! - the teapot's pixels that only smoke behind it falls on are the teapot's,
//!   byte for byte (and the smoke alone shows something there: it was hidden);
//! - the teapot's pixels under smoke in front of it are drawn over;
//! - away from the teapot the picture is the smoke's alone, byte for byte;
//! - an sRGB target holds the same picture as a linear one up to the
//!   transfer function: decoded, within the formats' rounding where nothing
//!   blends, and near it where smoke blends (each blend rounds to the
//!   target's own steps).

mod common;
#[path = "../examples/scene.rs"]
#[allow(dead_code)]
mod scene_example;

use glam::{Vec3, Vec4};
use scene_example::{render, Frame, Options, BACKGROUND};

const W: u32 = 320;
const H: u32 = 240;

fn px(img: &[u8], x: usize, y: usize) -> [u8; 3] {
    let i = (y * W as usize + x) * 4;
    [img[i], img[i + 1], img[i + 2]]
}

/// Nearest hit of the ray `o + t d` (t > 0) on the triangles (Möller–Trumbore).
fn cast(tris: &[[Vec3; 3]], o: Vec3, d: Vec3) -> Option<f32> {
    let mut best: Option<f32> = None;
    for [a, b, c] in tris {
        let (e1, e2) = (*b - *a, *c - *a);
        let p = d.cross(e2);
        let det = e1.dot(p);
        if det.abs() < 1e-12 {
            continue;
        }
        let s = o - *a;
        let u = s.dot(p) / det;
        let q = s.cross(e1);
        let v = d.dot(q) / det;
        let t = e2.dot(q) / det;
        if u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 1e-6 && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    }
    best
}

struct Sprite {
    x: f32,
    y: f32,
    r: f32,
    /// True: in front of the teapot along its pixel's ray; false: behind it;
    /// None: its ray misses the teapot, or it is too near the surface to say.
    front: Option<bool>,
}

/// Each marker's sprite as the renderer places it, and which side of the teapot it is on.
fn sprites(f: &Frame, tris: &[[Vec3; 3]], size: f32) -> Vec<Sprite> {
    let inv = (f.proj * f.view).inverse();
    let eye = f.view.inverse().transform_point3(Vec3::ZERO);
    f.markers
        .iter()
        .filter(|m| m.truncate().is_finite())
        .filter_map(|m| {
            let e = f.view * m.truncate().extend(1.0);
            let c = f.proj * e;
            let side = f.proj * (e + Vec4::new(size, 0.0, 0.0, 0.0));
            if c.w <= 1e-6 {
                return None;
            }
            let r = ((side.x / side.w - c.x / c.w).abs() * 0.5 * W as f32).clamp(0.5, 64.0);
            let (nx, ny) = (c.x / c.w, c.y / c.w);
            let far = inv.project_point3(Vec3::new(nx, ny, 1.0));
            let dir = (far - eye).normalize();
            let marker_t = (m.truncate() - eye).dot(dir);
            let front = cast(tris, eye, dir).and_then(|t| match marker_t - t {
                d if d < -0.02 => Some(true),
                d if d > 0.02 => Some(false),
                _ => None,
            });
            Some(Sprite {
                x: (nx * 0.5 + 0.5) * W as f32,
                y: (0.5 - ny * 0.5) * H as f32,
                r,
                front,
            })
        })
        .collect()
}

#[test]
fn smoke_is_hidden_behind_the_teapot_and_drawn_in_front() {
    if common::gpu("smoke_is_hidden_behind_the_teapot_and_drawn_in_front").is_none() {
        return;
    }
    // Two balls of smoke, placed from the camera of the last frame: one in
    // front of the teapot's left half, one behind its right half.
    let mut o = Options {
        frames: 4,
        width: W,
        height: H,
        formats: vec![wgpu::TextureFormat::Rgba8Unorm, wgpu::TextureFormat::Rgba8UnormSrgb],
        samples: 4,
        markers: 20_000,
        layers: true,
        balls: Vec::new(),
    };
    let (view, _) = scene_example::camera(o.frames - 1, &o);
    let inv = view.inverse();
    let (fwd, right) = (inv.transform_vector3(-Vec3::Z), inv.transform_vector3(Vec3::X));
    o.balls = vec![
        ((fwd * -0.5 - right * 0.2).to_array(), 0.14),
        ((fwd * 0.55 + right * 0.08).to_array(), 0.3),
    ];
    let mut last = None;
    let tris = pollster::block_on(render(&o, |f| {
        last = Some(f.clone());
        Ok(())
    }))
    .unwrap();
    let f = last.unwrap();
    let (c, srgb) = (&f.images[0], &f.images[1]);
    let (m, s) = (f.mesh_only.as_ref().unwrap(), f.smoke_only.as_ref().unwrap());
    let bg = BACKGROUND.map(|c| (c * 255.0).round() as u8);
    let (w, h) = (W as usize, H as usize);
    let teapot: Vec<bool> = (0..w * h).map(|i| px(m, i % w, i / w) != bg).collect();
    // Inside: the pixel and its 8 neighbours are teapot (MSAA blends its rim);
    // outside: none of them is.
    let all_around = |x: usize, y: usize, want: bool| {
        (x.saturating_sub(1)..=(x + 1).min(w - 1))
            .all(|xx| (y.saturating_sub(1)..=(y + 1).min(h - 1)).all(|yy| teapot[yy * w + xx] == want))
    };
    let spr = sprites(&f, &tris, 0.012);
    let behind = spr.iter().filter(|s| s.front == Some(false)).count();
    let in_front = spr.iter().filter(|s| s.front == Some(true)).count();
    assert!(
        behind > 200 && in_front > 200,
        "smoke on both sides of the teapot: {behind} behind, {in_front} in front"
    );
    // Pixels any sprite not known to be behind may touch (its disc, a pixel wider).
    let mut maybe_front = vec![false; w * h];
    let mut behind_centre = vec![false; w * h];
    for sp in &spr {
        let reach = sp.r + 1.5;
        let (x0, x1) = (
            (sp.x - reach).floor().max(0.0) as usize,
            ((sp.x + reach).ceil() as usize).min(w),
        );
        let (y0, y1) = (
            (sp.y - reach).floor().max(0.0) as usize,
            ((sp.y + reach).ceil() as usize).min(h),
        );
        if sp.front != Some(false) {
            for y in y0..y1 {
                for x in x0..x1 {
                    if (x as f32 + 0.5 - sp.x).hypot(y as f32 + 0.5 - sp.y) < reach {
                        maybe_front[y * w + x] = true;
                    }
                }
            }
        } else if sp.r >= 0.75 && sp.x >= 0.0 && sp.y >= 0.0 && (sp.x as usize) < w && (sp.y as usize) < h {
            behind_centre[sp.y as usize * w + sp.x as usize] = true;
        }
    }

    // WISP_SCENE_DUMP=DIR: the pictures, to look at when this fails.
    if let Ok(d) = std::env::var("WISP_SCENE_DUMP") {
        for (n, img) in [("scene", c), ("teapot", m), ("smoke", s), ("scene-srgb", srgb)] {
            scene_example::write_png(&std::path::Path::new(&d).join(format!("{n}.png")), W, H, img).unwrap();
        }
    }
    // 1 and 3: the teapot hides what is behind it.
    let (mut hidden, mut hidden_shown_alone) = (0, 0);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if behind_centre[i] && !maybe_front[i] && all_around(x, y, true) {
                hidden += 1;
                assert_eq!(
                    px(c, x, y),
                    px(m, x, y),
                    "({x}, {y}): smoke behind the teapot shows through"
                );
                hidden_shown_alone += (px(s, x, y) != bg) as usize;
            }
        }
    }
    assert!(hidden >= 100, "only {hidden} teapot pixels have smoke only behind them");
    assert!(
        hidden_shown_alone * 10 >= hidden * 9,
        "the smoke alone is there: {hidden_shown_alone} of {hidden}"
    );

    // 2: smoke in front of the teapot is drawn over it.
    let (mut over, mut drawn_over) = (0, 0);
    for sp in spr.iter().filter(|s| s.front == Some(true) && s.r >= 0.75) {
        let (x, y) = (sp.x as usize, sp.y as usize);
        if x < w && y < h && all_around(x, y, true) {
            over += 1;
            drawn_over += (px(c, x, y) != px(m, x, y)) as usize;
        }
    }
    assert!(over >= 100, "only {over} sprites in front of the teapot");
    assert!(
        drawn_over * 100 >= over * 95,
        "smoke in front drawn over the teapot: {drawn_over} of {over}"
    );

    // Away from the teapot, the picture is the smoke's alone.
    let (mut away, mut smoky) = (0, 0);
    for y in 0..h {
        for x in 0..w {
            if all_around(x, y, false) {
                away += 1;
                smoky += (px(s, x, y) != bg) as usize;
                assert_eq!(px(c, x, y), px(s, x, y), "({x}, {y}): away from the teapot");
            }
        }
    }
    assert!(
        smoky > 1000 && away > smoky,
        "{smoky} smoky of {away} pixels away from the teapot"
    );

    // sRGB: every colour is linear, so the sRGB target holds the linear
    // target's picture encoded: decoded, each pixel is within the two
    // formats' rounding of the linear one (half a step of each, and the sRGB
    // step is wide near white), a little more where many sprites blend (each
    // blend rounds to the target's own steps: on lavapipe 1.3 levels beyond
    // rounding on average, 7.7 at worst; colours converted twice, or not
    // encoded, are off by 17 on average).
    let lin = |b: u8| {
        let c = b as f64 / 255.0;
        255.0
            * if c <= 0.04045 {
                c / 12.92
            } else {
                ((c + 0.055) / 1.055).powf(2.4)
            }
    };
    let (mut plain, mut blended, mut blend_err, mut worst_blend) = (0, 0, 0f64, 0f64);
    for y in 0..h {
        for x in 0..w {
            let (a, b) = (px(c, x, y), px(srgb, x, y));
            let mut err = 0f64;
            for k in 0..3 {
                let step = (lin(b[k].saturating_add(1)) - lin(b[k].saturating_sub(1))) / 2.0;
                err = err.max(((lin(b[k]) - a[k] as f64).abs() - 0.5 * step - 0.5).max(0.0));
            }
            if px(s, x, y) == bg && (all_around(x, y, true) || all_around(x, y, false)) {
                plain += 1;
                assert!(
                    err < 1e-3,
                    "({x}, {y}): sRGB {b:?} is not linear {a:?} encoded, where nothing blends"
                );
            } else if px(s, x, y) != bg {
                blended += 1;
                blend_err += err;
                worst_blend = worst_blend.max(err);
            }
        }
    }
    assert!(
        plain > 1000 && blended > 1000,
        "{plain} plain, {blended} blended pixels"
    );
    let mean = blend_err / blended as f64;
    assert!(mean < 2.5 && worst_blend < 16.0, "sRGB against linear where smoke blends: {mean:.3} levels beyond rounding on average, {worst_blend:.2} at worst");
    eprintln!("scene example: {behind} sprites behind, {in_front} in front; {hidden} hidden pixels, {over} over; sRGB blend error {mean:.3} mean, {worst_blend:.2} worst");
}
