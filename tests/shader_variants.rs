//! Pipelines specialised per kind of frame (the shaders' override
//! constants SHADING, PERSPECTIVE, CLIPPING, GRADIENT_OPACITY) draw what
//! the general pipeline draws, for every mode with and without gradient
//! specular, clipping, perspective and gradient opacity; and empty-space
//! skipping draws what every sample draws. Every variant's WGSL is validated with naga in the unit
//! tests (src/render/shaders.rs); this checks them on a real driver.

mod common;

use common::render::{difference, renderer, top_view, write_diff};
use penumbra::frame::{FrameParams, Mode};
use penumbra::geometry::{ClipPlane, Projection};
use penumbra::phantom::PhantomKind;
use penumbra::render::Variant;
use penumbra::transfer::{OpacityPoint, TransferFunction};

#[test]
fn every_specialised_pipeline_draws_what_the_general_one_draws() {
    let test = "every_specialised_pipeline_draws_what_the_general_one_draws";
    let Some(mut r) = renderer(test) else { return };
    let v = PhantomKind::ShadowScene.generate([48, 48, 48]);
    let tf = TransferFunction::default_for(v.modality(), v.value_range());
    // Homogeneous regions fade, surfaces stay.
    let edges = tf.clone().with_gradient_opacity(vec![OpacityPoint::new(20.0, 0.1), OpacityPoint::new(200.0, 1.0)]);
    r.set_volume(&v).expect("upload");
    let mut variants = std::collections::HashSet::new();
    for mode in Mode::ALL {
        for (specular, clipped, perspective, gradient_opacity) in [
            (false, false, false, false),
            (true, false, false, false),
            (false, true, false, false),
            (true, true, true, false),
            (false, false, true, false),
            (false, false, false, true),
            (true, true, true, true),
        ] {
            r.set_transfer_function(if gradient_opacity { &edges } else { &tf }, v.value_range());
            let mut params: FrameParams = top_view(mode, (120, 80));
            params.camera.elevation_rad = 1.0;
            params.gradient_specular = specular;
            params.shading.specular = 0.6;
            if clipped {
                params
                    .clipping
                    .push(ClipPlane::new(glam::DVec3::new(0.0, 0.0, 10.0), glam::DVec3::new(0.2, 0.1, -1.0)));
            }
            if perspective {
                params.camera.projection = Projection::Perspective { fov_y_rad: 0.6 };
            }
            variants.insert(Variant::of(&r.plan(&params).unwrap(), gradient_opacity));
            r.set_specialised(true);
            let special = r.render(&params).expect("specialised").image;
            r.set_specialised(false);
            let general = r.render(&params).expect("general").image;
            let d = difference(&special, &general);
            let name = format!(
                "variant-{mode}-specular{specular}-clip{clipped}-perspective{perspective}-gradient{gradient_opacity}"
            );
            let lit = general.pixels().filter(|p| p[3] > 0 && (p[0] > 8 || p[1] > 8 || p[2] > 8)).count();
            assert!(lit > 100, "{name}: nearly empty ({lit} lit pixels)");
            if d.max > 1 {
                let path = write_diff(&name, &special, &general);
                panic!("{name}: specialised vs general max {} levels; see {}", d.max, path.display());
            }
        }
    }
    r.set_specialised(true);
    assert!(variants.len() >= 12, "only {} variants exercised", variants.len());
}

/// Empty-space skipping (the occupancy the shaders test before sampling)
/// changes no image: every mode, orthographic and in perspective, the light
/// ahead and behind the view plane, drawn with skipping and with every
/// sample taken — and again after the transfer function changes what shows,
/// so that a brick skipped under the first would be drawn under the second;
/// then with gradient opacity and a clip plane. The volume's sides are no
/// multiples of the bricks' 8 cells, so its last bricks are partial.
#[test]
fn skipping_empty_bricks_draws_what_every_sample_draws() {
    let test = "skipping_empty_bricks_draws_what_every_sample_draws";
    let Some(mut r) = renderer(test) else { return };
    let v = PhantomKind::SheppLogan.generate([45, 50, 37]);
    r.set_volume(&v).expect("upload");
    // Bone alone (the skull: most bricks transparent), then the soft tissue
    // too, then its surfaces alone (gradient opacity), clipped.
    let bone = TransferFunction::slicer_ct_bone();
    let soft = TransferFunction::default_for(v.modality(), v.value_range());
    let edges = soft.clone().with_gradient_opacity(vec![OpacityPoint::new(20.0, 0.1), OpacityPoint::new(200.0, 1.0)]);
    let mut transparent = Vec::new();
    for (tf_name, tf) in [("bone", &bone), ("soft", &soft), ("edges-clipped", &edges)] {
        r.set_transfer_function(tf, v.value_range());
        transparent.push(r.transparent_bricks().expect("an occupancy"));
        let clipped = tf_name == "edges-clipped";
        let modes: &[Mode] = if clipped { &[Mode::Slicing, Mode::Mdos] } else { &Mode::ALL };
        for &mode in modes {
            // The light behind the view plane only where it shades (a light pass from each side).
            let views: &[(bool, f64)] = if clipped {
                &[(false, 35.0)]
            } else if mode.occlusion() {
                &[(false, 35.0), (true, 35.0), (false, 120.0)]
            } else {
                &[(false, 35.0), (true, 35.0)]
            };
            for &(perspective, tilt_deg) in views {
                let mut params: FrameParams = top_view(mode, (96, 80));
                params.camera.elevation_rad = 0.4;
                params.light.tilt_rad = f64::to_radians(tilt_deg);
                if perspective {
                    params.camera.projection = Projection::Perspective { fov_y_rad: 0.6 };
                }
                if clipped {
                    params
                        .clipping
                        .push(ClipPlane::new(glam::DVec3::new(0.0, 0.0, 5.0), glam::DVec3::new(0.2, 0.1, -1.0)));
                }
                r.set_empty_space_skipping(true);
                let skipping = r.render(&params).expect("skipping").image;
                r.set_empty_space_skipping(false);
                let every = r.render(&params).expect("every sample").image;
                let name = format!("skipping-{tf_name}-{mode}-perspective{perspective}-tilt{tilt_deg}");
                let lit = every.pixels().filter(|p| p[3] > 0 && (p[0] > 8 || p[1] > 8 || p[2] > 8)).count();
                assert!(lit > 100, "{name}: nearly empty ({lit} lit pixels)");
                let d = difference(&skipping, &every);
                if d.max > 0 {
                    let path = write_diff(&name, &skipping, &every);
                    panic!("{name}: skipping vs every sample max {} levels; see {}", d.max, path.display());
                }
            }
        }
    }
    r.set_empty_space_skipping(true);
    // Something was skipped under each, and the bricks were classified
    // again when the transfer function changed.
    assert!(
        transparent.iter().all(|&n| n > 0) && transparent[0] != transparent[1],
        "transparent bricks {transparent:?}"
    );
}
