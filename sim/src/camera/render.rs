//! Rendering a camera sample: per-pixel rays through the scene, supersampling on surface
//! boundaries, the sensor, and the labels read off the rendered scene.

use std::f64::consts::TAU;

use unbolt_datasets::{DepthImage, RgbImage, VisionLabels, alignment_quality, is_aligned};

use crate::camera::geometry::v3;
use crate::camera::heads::Head;
use crate::camera::params::{VisionParams, cover_from_camera};
use crate::camera::sensor::expose;
use crate::camera::shading::{PixelInfo, Scene};

/// Fraction of the head's outline (a circle at 80 % of its height) that projects into the image.
fn head_in_frame(p: &VisionParams, head: &Head) -> f64 {
    let camera_from_cover = cover_from_camera(&p.screw).inverse();
    let n = 32;
    let inside = (0..n)
        .filter(|&i| {
            let a = TAU * i as f64 / n as f64;
            let q = nalgebra::Point3::new(
                head.radius * a.cos(),
                head.radius * a.sin(),
                0.8 * head.height,
            );
            let c = camera_from_cover * q;
            p.camera.project([c.x, c.y, c.z]).is_some_and(|uv| {
                uv[0] >= -0.5
                    && uv[1] >= -0.5
                    && uv[0] <= f64::from(p.camera.width) - 0.5
                    && uv[1] <= f64::from(p.camera.height) - 0.5
            })
        })
        .count();
    inside as f64 / n as f64
}

/// Sub-pixel offsets of the extra samples on edges (rotated grid).
const EDGE_SAMPLES: [(f64, f64); 4] = [
    (-0.125, -0.375),
    (0.375, -0.125),
    (0.125, 0.375),
    (-0.375, 0.125),
];

/// The image, the depth image (if the camera has a depth stream) and the labels of a scene.
pub(crate) fn render(p: &VisionParams) -> (RgbImage, Option<DepthImage>, VisionLabels) {
    let r = render_scene(p);
    (r.image, r.depth, r.labels)
}

/// A rendered scene.
pub(super) struct Rendered {
    pub(super) image: RgbImage,
    pub(super) depth: Option<DepthImage>,
    pub(super) labels: VisionLabels,
    /// What each pixel's centre ray hit (read by the tests).
    #[cfg_attr(not(test), allow(dead_code))]
    pub(super) info: Vec<PixelInfo>,
}

/// The image, the depth image, the labels, and what each pixel's centre ray hit.
pub(super) fn render_scene(p: &VisionParams) -> Rendered {
    let scene = Scene::new(p);
    let (w, h) = (p.camera.width as usize, p.camera.height as usize);
    let mut radiance = vec![v3(0.0, 0.0, 0.0); w * h];
    let mut info = vec![PixelInfo::default(); w * h];
    for y in 0..h {
        for x in 0..w {
            let d = scene.ray(x as f64, y as f64);
            radiance[y * w + x] = scene.trace(d, &mut info[y * w + x]);
        }
    }
    // Supersample pixels on a surface boundary.
    for y in 0..h {
        for x in 0..w {
            let s = info[y * w + x].surf;
            let differs = (x > 0 && info[y * w + x - 1].surf != s)
                || (x + 1 < w && info[y * w + x + 1].surf != s)
                || (y > 0 && info[(y - 1) * w + x].surf != s)
                || (y + 1 < h && info[(y + 1) * w + x].surf != s);
            if differs {
                let mut acc = radiance[y * w + x];
                let mut scratch = PixelInfo::default();
                for (dx, dy) in EDGE_SAMPLES {
                    let d = scene.ray(x as f64 + dx, y as f64 + dy);
                    acc = acc + scene.trace(d, &mut scratch);
                }
                radiance[y * w + x] = acc * (1.0 / (1 + EDGE_SAMPLES.len()) as f64);
            }
        }
    }

    // Optics, then the sensor.
    let (img, luminance) = expose(radiance, w, h, &p.sensor);
    let mut head_sum = 0.0;
    let mut head_n = 0usize;
    for (i, lum) in luminance.iter().enumerate() {
        if info[i].head_visible && info[i].surf >= 3 && info[i].surf <= 4 {
            head_sum += lum;
            head_n += 1;
        }
    }

    // Labels.
    let head_px = info.iter().filter(|i| i.head).count();
    let visible_px = info
        .iter()
        .filter(|i| i.head && (i.surf == 3 || i.surf == 4))
        .count();
    let rusty_px = info
        .iter()
        .filter(|i| i.head && (i.surf == 3 || i.surf == 4) && i.rusty)
        .count();
    let visible_frac = if head_px > 0 {
        visible_px as f64 / head_px as f64
    } else {
        0.0
    };
    let in_frame = head_in_frame(p, &scene.head);
    let mean_head = if head_n > 0 {
        head_sum / head_n as f64
    } else {
        0.0
    };
    let pattern_visible = in_frame >= 0.85
        && head_px >= 20
        && visible_frac >= 0.6
        && (0.06..=0.94).contains(&mean_head);
    let labels = VisionLabels {
        pose: p.screw.with_yaw_modulo(p.class.yaw_period_rad()),
        class: p.class,
        rust: p.rust.level,
        rust_coverage: if visible_px > 0 {
            rusty_px as f32 / visible_px as f32
        } else {
            0.0
        },
        obstacle: p.obstacle.kind(),
        obstructed: p.obstructed(),
        obstacle_coverage: if head_px > 0 {
            (1.0 - visible_frac) as f32
        } else {
            0.0
        },
        aligned: is_aligned(&p.screw),
        alignment_quality: alignment_quality(&p.screw) as f32,
        pattern_visible,
        head_in_frame: in_frame as f32,
    };
    let depth = p
        .depth
        .as_ref()
        .map(|d| crate::camera::depth::measure(&p.camera, d, &info, &img));
    Rendered {
        image: img,
        depth,
        labels,
        info,
    }
}

#[cfg(test)]
mod tests {
    use unbolt_datasets::{Distribution, RustLevel, ScrewClass, ScrewPose};

    use super::*;
    use crate::camera::depth::depth_sigma_m;
    use crate::camera::intrinsics::CameraIntrinsics;
    use crate::camera::params::{DepthParams, Finish, Obstacle};
    use crate::camera::sample::sample_vision_params;

    /// A scene that shows geometry only: the head bright and matte, the cover nearly black,
    /// uniform light (so a pixel's level is albedo × ambient occlusion), no noise or blur, the
    /// camera looking straight down the screw axis from 50 mm.
    fn plain_scene(class: ScrewClass, yaw_rad: f64) -> VisionParams {
        let mut p = sample_vision_params(Distribution::Lab, 3, 0, 192);
        p.camera = CameraIntrinsics::d405_square(192);
        p.screw = ScrewPose {
            x_m: 0.0,
            y_m: 0.0,
            z_m: 0.05,
            tilt_x_rad: 0.0,
            tilt_y_rad: 0.0,
            yaw_rad,
        };
        p.class = class;
        p.head_scale = 1.0;
        p.head_finish = Finish {
            albedo: [0.8; 3],
            specular: [0.0; 3],
            shininess: 10.0,
        };
        p.cover.finish = Finish {
            albedo: [0.02; 3],
            specular: [0.0; 3],
            shininess: 10.0,
        };
        p.cover.texture = 0.0;
        p.cover.grime = 0.0;
        p.cover.edge = None;
        p.sticker = None;
        p.rust.level = RustLevel::None;
        p.obstacle = Obstacle::None;
        p.lights.clear();
        p.ambient = [1.0; 3];
        p.env_level = 0.0;
        p.env_patches.clear();
        p.sensor.exposure = 1.0;
        p.sensor.white_balance = [1.0; 3];
        p.sensor.full_well_e = 1e12;
        p.sensor.read_noise_e = 0.0;
        p.sensor.blur_px = 0.0;
        p.sensor.motion_px = 0.0;
        p.sensor.vignetting = 0.0;
        p.sensor.bloom = 0.0;
        p
    }

    /// Radius (m) at which a class's yaw feature is probed: along angle 0 of the screw frame
    /// the probe lies on the feature (a hexagon's corner, a recess's lobe, arm or slot), along
    /// angle period/2 it does not (hand-derived from the head dimensions in `heads.rs`).
    fn probe_radius_m(class: ScrewClass) -> f64 {
        match class {
            // 0.93 × the corner radius (7.51 mm); the flats are at 6.5 mm.
            ScrewClass::Hex => 0.93 * 0.013 / 3f64.sqrt(),
            // 0.93 × 5.77 mm; the flats are at 5 mm, the flange beyond them.
            ScrewClass::FlangeHex => 0.93 * 0.010 / 3f64.sqrt(),
            // Socket corners at 2.89 mm, flats at 2.5 mm.
            ScrewClass::SocketCap => 0.0027,
            // Lobe centres at 2.21 mm (radius 0.55 mm); 30° off, 1.17 mm from the nearest lobe.
            ScrewClass::TorxButton => 0.0023,
            // Arms 0.65 mm wide each side; 45° off, 1.41 mm from either arm.
            ScrewClass::PhillipsPan => 0.0020,
            // Slot 0.8 mm wide each side; 90° off, on the top face.
            ScrewClass::SlottedCheese => 0.0030,
        }
    }

    /// Whether the feature (along angle 0) is nearer the camera than the surface beside it:
    /// a hexagon's corner stands above the cover or flange, a recess lies below the top face.
    fn feature_is_nearer(class: ScrewClass) -> bool {
        matches!(class, ScrewClass::Hex | ScrewClass::FlangeHex)
    }

    /// The pixel where the point at `angle_rad` and `radius_m` on the head's top face, in the
    /// frame of the label pose, projects.
    fn pixel_of(labels: &VisionLabels, p: &VisionParams, angle_rad: f64, radius_m: f64) -> usize {
        let h = labels.class.head_height_m() * p.head_scale;
        let q = labels.pose.camera_from_screw()
            * nalgebra::Point3::new(radius_m * angle_rad.cos(), radius_m * angle_rad.sin(), -h);
        let uv = p.camera.project([q.x, q.y, q.z]).unwrap();
        let (u, v) = (uv[0].round() as usize, uv[1].round() as usize);
        assert!(u < p.camera.width as usize && v < p.camera.height as usize);
        v * p.camera.width as usize + u
    }

    fn level(img: &RgbImage, i: usize) -> f64 {
        img.pixels[i * 3..i * 3 + 3]
            .iter()
            .map(|&c| f64::from(c))
            .sum::<f64>()
            / 3.0
    }

    /// Fraction of pixels whose level differs by more than 8 (of 255).
    fn differing(a: &RgbImage, b: &RgbImage) -> f64 {
        let n = (a.width * a.height) as usize;
        (0..n)
            .filter(|&i| (level(a, i) - level(b, i)).abs() > 8.0)
            .count() as f64
            / n as f64
    }

    #[test]
    fn the_rendered_head_turns_by_its_yaw_label() {
        // 22.9°: far enough from every multiple of a half-period that a head turned by twice
        // its label misses every probe.
        let yaw = 0.4;
        for class in ScrewClass::ALL {
            let period = class.yaw_period_rad();
            let r = probe_radius_m(class);
            let near = feature_is_nearer(class);
            let renders: Vec<_> = [yaw, yaw + period / 2.0, yaw + period]
                .into_iter()
                .map(|y| {
                    let p = plain_scene(class, y);
                    let r = render_scene(&p);
                    (p, r.image, r.labels, r.info)
                })
                .collect();
            for (p, img, labels, info) in &renders[..2] {
                // On the feature (angle 0 of the label frame) and half a period beside it.
                let on = pixel_of(labels, p, 0.0, r);
                let off = pixel_of(labels, p, period / 2.0, r);
                let yaw_deg = p.screw.yaw_rad.to_degrees();
                let (d_on, d_off) = (info[on].distance_m, info[off].distance_m);
                assert!(
                    (d_on < d_off - 0.0005) == near && (d_on - d_off).abs() > 0.0005,
                    "{class:?} at yaw {yaw_deg:.1}°: ray distance on the feature {:.2} mm, beside \
                     it {:.2} mm",
                    d_on * 1e3,
                    d_off * 1e3
                );
                // The hexagon and the flange share a finish: only the depth tells them apart.
                if class != ScrewClass::FlangeHex {
                    let (l_on, l_off) = (level(img, on), level(img, off));
                    assert!(
                        (l_on > l_off + 20.0) == near && (l_on - l_off).abs() > 20.0,
                        "{class:?} at yaw {yaw_deg:.1}°: level on the feature {l_on}, beside it \
                         {l_off}"
                    );
                }
            }
            // Half a period on, the feature lies where the previous one's gap was ...
            let (p0, _, l0, info0) = &renders[0];
            let (_, _, _, info1) = &renders[1];
            let on0 = pixel_of(l0, p0, 0.0, r);
            assert!(
                (info0[on0].distance_m - info1[on0].distance_m).abs() > 0.0005,
                "{class:?}: yaw {:.1}° and {:.1}° look the same at the feature",
                yaw.to_degrees(),
                (yaw + period / 2.0).to_degrees()
            );
            // ... so the two images differ, while a full period on the head looks the same.
            let half = differing(&renders[0].1, &renders[1].1);
            let full = differing(&renders[0].1, &renders[2].1);
            assert!(
                half > 0.001 && full < 0.0001,
                "{class:?}: {:.3} % of pixels differ half a period on, {:.3} % a full period on",
                half * 100.0,
                full * 100.0
            );
        }
    }

    fn depth_params(subpixel_px: f64, offset_m: f64) -> DepthParams {
        DepthParams {
            unit_m: 1e-4,
            baseline_m: 0.018,
            focal_px: 650.0,
            subpixel_px,
            offset_m,
            max_incidence_rad: 75f64.to_radians(),
            range_m: [0.03, 0.5],
            dropout: 0.0,
            noise_seed: 99,
        }
    }

    /// The camera z where the ray through pixel (u, v) meets the cover plane of `pose`: the
    /// plane through the screw origin normal to the screw axis (hand derivation, independent of
    /// the ray caster), and the angle between that ray and the plane's normal.
    fn cover_plane_hit(p: &VisionParams, u: f64, v: f64) -> (f64, f64) {
        let iso = p.screw.camera_from_screw();
        let n = iso.rotation * nalgebra::Vector3::z();
        let o = iso.translation.vector;
        let d = nalgebra::Vector3::new(
            (u - p.camera.cx) / p.camera.fx,
            (v - p.camera.cy) / p.camera.fy,
            1.0,
        );
        let z = n.dot(&o) / n.dot(&d);
        (z, (n.dot(&d).abs() / d.norm()).acos())
    }

    /// Residuals (measured − plane depth) over the valid cover pixels of a scene, in metres.
    fn cover_residuals(p: &VisionParams) -> Vec<(f64, f64)> {
        let r = render_scene(p);
        let depth = r.depth.unwrap();
        let w = p.camera.width as usize;
        (0..depth.pixels.len())
            .filter(|&i| r.info[i].surf == 0 && depth.pixels[i] != 0)
            .map(|i| {
                let (u, v) = ((i % w) as f64, (i / w) as f64);
                let (z, _) = cover_plane_hit(p, u, v);
                (z, f64::from(depth.pixels[i]) * depth.unit_m - z)
            })
            .collect()
    }

    fn mean_std(v: &[f64]) -> (f64, f64) {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64;
        (m, var.sqrt())
    }

    #[test]
    fn cover_depth_is_the_plane_distance_within_the_noise_model() {
        // A tilted cover 70 mm and 140 mm away: the residual against the plane is the offset
        // plus noise of σ = z²·σ_d/(f·B) (0.21 mm and 0.84 mm at σ_d = 0.5 px), so the noise
        // quadruples when the distance doubles.
        let mut sigmas = Vec::new();
        for z in [0.07, 0.14] {
            let mut p = plain_scene(ScrewClass::SocketCap, 0.2);
            p.camera = CameraIntrinsics::d405_square(96);
            p.screw.z_m = z;
            p.screw.tilt_x_rad = 0.12;
            p.screw.tilt_y_rad = -0.08;
            let dp = depth_params(0.5, 2e-4);
            p.depth = Some(dp);
            let res = cover_residuals(&p);
            assert!(res.len() > 5000, "{} valid cover pixels", res.len());
            let errs: Vec<f64> = res.iter().map(|r| r.1).collect();
            let (mean, std) = mean_std(&errs);
            // Quantisation to 0.1 mm adds a variance of unit²/12.
            let expect: Vec<f64> = res
                .iter()
                .map(|r| depth_sigma_m(&dp, r.0).powi(2) + 1e-8 / 12.0)
                .collect();
            let expect_std = (expect.iter().sum::<f64>() / expect.len() as f64).sqrt();
            assert!(
                (mean - 2e-4).abs() < 0.1 * expect_std,
                "z {z}: mean residual {:.4} mm, offset 0.2 mm",
                mean * 1e3
            );
            assert!(
                (std / expect_std - 1.0).abs() < 0.1,
                "z {z}: residual σ {:.4} mm, model {:.4} mm",
                std * 1e3,
                expect_std * 1e3
            );
            sigmas.push(std);
        }
        let ratio = sigmas[1] / sigmas[0];
        assert!(
            (3.4..4.6).contains(&ratio),
            "σ ratio {ratio}, z² predicts ≈ 4"
        );
    }

    #[test]
    fn grazing_and_glare_have_no_depth() {
        // The cover turned 80° from the optical axis: across the 34° field of view the rays meet
        // it between about 63° and 97°; past 75° there must be no depth, well before it there
        // must be (no dropout, no glare in this scene).
        let mut p = plain_scene(ScrewClass::Hex, 0.0);
        p.camera = CameraIntrinsics::d405_square(96);
        p.screw.z_m = 0.09;
        p.screw.tilt_x_rad = 80f64.to_radians();
        p.depth = Some(depth_params(0.05, 0.0));
        let r = render_scene(&p);
        let depth = r.depth.unwrap();
        let (mut grazing, mut grazing_valid, mut facing, mut facing_valid) = (0, 0, 0, 0);
        for i in 0..depth.pixels.len() {
            if r.info[i].surf != 0 {
                continue;
            }
            let (_, angle) = cover_plane_hit(&p, (i % 96) as f64, (i / 96) as f64);
            if angle > 76f64.to_radians() {
                grazing += 1;
                grazing_valid += usize::from(depth.pixels[i] != 0);
            } else if angle < 74f64.to_radians() {
                facing += 1;
                facing_valid += usize::from(depth.pixels[i] != 0);
            }
        }
        assert!(
            grazing > 500 && facing > 500,
            "{grazing} grazing, {facing} facing pixels"
        );
        assert_eq!(
            grazing_valid, 0,
            "{grazing_valid} of {grazing} grazing pixels have depth"
        );
        assert_eq!(
            facing_valid, facing,
            "{facing_valid} of {facing} facing pixels have depth"
        );

        // Over-exposed: the bright head saturates (glare), the dark cover does not.
        let mut p = plain_scene(ScrewClass::Hex, 0.0);
        p.camera = CameraIntrinsics::d405_square(96);
        p.screw.z_m = 0.09;
        p.sensor.exposure = 10.0;
        p.depth = Some(depth_params(0.05, 0.0));
        let r = render_scene(&p);
        let depth = r.depth.unwrap();
        let head_top: Vec<usize> = (0..depth.pixels.len())
            .filter(|&i| r.info[i].surf == 3 && r.info[i].cos_incidence > 0.99)
            .collect();
        assert!(head_top.len() > 50);
        assert!(head_top.iter().all(|&i| r.image.pixels[i * 3] == 255));
        assert!(head_top.iter().all(|&i| depth.pixels[i] == 0));
        let cover_valid = (0..depth.pixels.len())
            .filter(|&i| r.info[i].surf == 0 && depth.pixels[i] != 0)
            .count();
        assert!(cover_valid > 5000, "{cover_valid} cover pixels with depth");
    }
}
