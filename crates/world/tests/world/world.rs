//! Integration tests of the synthetic world: determinism, projection correctness, labels,
//! and the on-disk layout read back by `focusdrive-data`.

use focusdrive_data::layout::{
    image_rel_path, read_split, samples_to_jsonl, SAMPLES_FILE, SCENES_FILE,
};
use focusdrive_format::PatchGrid;
use focusdrive_pdm::scene::scenes_to_jsonl;
use focusdrive_world::camera::Camera;
use focusdrive_world::geometry::Pose;
use focusdrive_world::render::{actor_drawable, render, scene_drawables, Drawable, Part};
use focusdrive_world::scenario::generate;
use focusdrive_world::scene::{
    generate_scene, SceneOptions, MAX_FOCI, MAX_OBJECTS, RELEVANT_RISK, RISK_RULE,
};
use focusdrive_world::sim::{simulate, T0_INDEX};

#[test]
fn same_seed_same_scene_different_seed_different_scene() {
    let opts = SceneOptions {
        width: 128,
        height: 72,
    };
    let a = generate_scene(7, opts);
    let b = generate_scene(7, opts);
    assert_eq!(a.sample, b.sample);
    assert_eq!(a.pdm, b.pdm);
    assert_eq!(a.image, b.image);
    assert_eq!(a.gaze, b.gaze);
    let c = generate_scene(8, opts);
    assert_ne!(a.sample.token, c.sample.token);
    assert_ne!(a.pdm.frames, c.pdm.frames);
}

/// Rendering with and without one object changes pixels only inside its exact image box;
/// drawn as one solid box, the changed pixels reach every side of it (so the box is tight).
#[test]
fn rendered_object_fills_exactly_its_projected_box() {
    let mut checked = 0;
    for seed in 0..30u64 {
        let w = generate(seed);
        let sim = simulate(&w.plan, &w.actors, &w.ego);
        let cam = Camera::new(256, 144, sim.ego[T0_INDEX].pose);
        for (i, actor) in w.actors.iter().enumerate() {
            let pose: Pose = sim.actors[i][T0_INDEX].pose;
            let d = actor_drawable(actor, pose);
            let Some(b) = cam.image_box(&d.bound) else {
                continue;
            };
            // Only objects fully inside the image and not cut by the near plane.
            if b.u0 <= 0.0 || b.v0 <= 0.0 || b.u1 >= 256.0 || b.v1 >= 144.0 || b.area() < 30.0 {
                continue;
            }
            let without = render(&w.map, &cam, &[]).image;
            let composite = render(&w.map, &cam, std::slice::from_ref(&d)).image;
            for (x, y, p) in composite.enumerate_pixels() {
                if *p != *without.get_pixel(x, y) {
                    let (xc, yc) = (x as f64 + 0.5, y as f64 + 0.5);
                    assert!(
                        xc > b.u0 && xc < b.u1 && yc > b.v0 && yc < b.v1,
                        "seed {seed} {}: pixel ({x},{y}) outside {b:?}",
                        actor.id
                    );
                }
            }
            let solid = Drawable {
                parts: vec![Part {
                    shape: d.bound,
                    colour: [255, 0, 255],
                    emissive: true,
                }],
                bound: d.bound,
            };
            let with = render(&w.map, &cam, &[solid]).image;
            let (mut u_lo, mut u_hi, mut v_lo, mut v_hi) = (u32::MAX, 0, u32::MAX, 0);
            for (x, y, p) in with.enumerate_pixels() {
                if *p != *without.get_pixel(x, y) {
                    let (xc, yc) = (x as f64 + 0.5, y as f64 + 0.5);
                    assert!(
                        xc > b.u0 - 0.5 && xc < b.u1 + 0.5 && yc > b.v0 - 0.5 && yc < b.v1 + 0.5,
                        "seed {seed} {}: pixel ({x},{y}) outside {b:?}",
                        actor.id
                    );
                    (u_lo, u_hi, v_lo, v_hi) = (u_lo.min(x), u_hi.max(x), v_lo.min(y), v_hi.max(y));
                }
            }
            if u_lo == u32::MAX {
                continue; // same colour as the background everywhere (can only happen for tiny boxes)
            }
            assert!(
                (u_lo as f64 - b.u0).abs() <= 1.5 && (u_hi as f64 + 1.0 - b.u1).abs() <= 1.5,
                "seed {seed} {}: u {u_lo}..{u_hi} vs {b:?}",
                actor.id
            );
            assert!(
                (v_lo as f64 - b.v0).abs() <= 1.5 && (v_hi as f64 + 1.0 - b.v1).abs() <= 1.5,
                "seed {seed} {}: v {v_lo}..{v_hi} vs {b:?}",
                actor.id
            );
            checked += 1;
        }
    }
    assert!(checked >= 20, "only {checked} objects checked");
}

#[test]
fn labels_are_consistent() {
    let opts = SceneOptions::default();
    let mut focused = 0;
    for seed in 0..40u64 {
        let s = generate_scene(seed, opts);
        s.sample
            .validate()
            .unwrap_or_else(|e| panic!("seed {seed}: {e:?}"));
        s.pdm
            .validate()
            .unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        assert_eq!(s.sample.token, s.pdm.token);
        assert_eq!((s.image.width(), s.image.height()), (512, 288));
        assert_eq!((s.gaze.width(), s.gaze.height()), (512, 288));
        assert_eq!(
            s.gaze.pixels().map(|p| p.0[0]).max(),
            Some(255),
            "seed {seed}: gaze map peaks at 255"
        );
        // The future in the sample is the PDM scene's human trajectory.
        let human = s.pdm.human.clone().expect("human");
        for (w, h) in s.sample.future.iter().zip(&human) {
            assert!((w.x - h.x).abs() < 1e-9 && (w.y - h.y).abs() < 1e-9);
        }
        assert!(s.sample.meta_action.is_some());
        if let Some(f) = &s.sample.focus {
            focused += 1;
            let [u0, v0, u1, v1] = f.object.image_box;
            let [u, v] = f.object.location;
            assert!(
                u0 < u1
                    && v0 < v1
                    && (u * 512.0 - (u0 + u1) / 2.0).abs() < 1e-9
                    && (v * 288.0 - (v0 + v1) / 2.0).abs() < 1e-9
            );
            assert!(["ttc", "safety_field", "traffic_light"].contains(&f.rule.as_str()));
            // The gaze map is brighter at the focus than its mean.
            let g = s
                .gaze
                .get_pixel(((u * 512.0) as u32).min(511), ((v * 288.0) as u32).min(287))
                .0[0] as f64;
            let mean = s.gaze.pixels().map(|p| p.0[0] as f64).sum::<f64>() / (512.0 * 288.0);
            assert!(
                g > mean,
                "seed {seed}: gaze {g} at the focus vs mean {mean}"
            );
        }
    }
    assert!(focused >= 8, "only {focused} of 40 scenes have a focus");
}

/// Multi-focus labels: the focus is flagged, its extra foci follow by decreasing risk (flagged
/// or relevant by risk), each a distinct object, at most `MAX_FOCI`; some scenes have more
/// than one (else the variant would learn nothing new).
#[test]
fn extra_foci_are_ordered_flagged_objects() {
    let mut multi = 0;
    for seed in 0..40u64 {
        let s = generate_scene(seed, SceneOptions::default()).sample;
        let foci: Vec<_> = s.foci().collect();
        assert!(foci.len() <= MAX_FOCI, "seed {seed}: {} foci", foci.len());
        assert!(s.focus.is_some() || s.extra_foci.is_empty(), "seed {seed}");
        for w in foci.windows(2) {
            assert!(
                w[0].risk >= w[1].risk,
                "seed {seed}: {} before {}",
                w[0].risk,
                w[1].risk
            );
        }
        let mut tokens: Vec<&str> = foci.iter().map(|f| f.object.token.as_str()).collect();
        tokens.sort_unstable();
        tokens.dedup();
        assert_eq!(tokens.len(), foci.len(), "seed {seed}: one object twice");
        for f in &foci {
            let flagged = ["ttc", "safety_field", "traffic_light"].contains(&f.rule.as_str());
            assert!(
                flagged || (f.rule == RISK_RULE && f.risk >= RELEVANT_RISK),
                "seed {seed}"
            );
            // Every focus is one of the scene's warm-up objects (the visible ones ahead).
            assert!(
                s.objects.iter().any(|o| o.token == f.object.token)
                    || s.objects.len() == MAX_OBJECTS,
                "seed {seed}: focus {} not among the objects",
                f.object.token
            );
        }
        multi += usize::from(foci.len() > 1);
    }
    assert!(
        multi >= 8,
        "only {multi} of 40 scenes have more than one focus"
    );
}

#[test]
fn layout_written_from_world_reads_back() {
    let dir = tempfile::tempdir().expect("temp dir");
    let split = dir.path().join("navtrain");
    std::fs::create_dir_all(split.join("images")).expect("mkdir");
    let opts = SceneOptions {
        width: 192,
        height: 108,
    };
    let scenes: Vec<_> = (100..104u64).map(|s| generate_scene(s, opts)).collect();
    for s in &scenes {
        s.image
            .save(split.join(image_rel_path(&s.sample.token, "png")))
            .expect("png");
    }
    let samples: Vec<_> = scenes.iter().map(|s| s.sample.clone()).collect();
    let pdm: Vec<_> = scenes.iter().map(|s| s.pdm.clone()).collect();
    std::fs::write(split.join(SAMPLES_FILE), samples_to_jsonl(&samples)).expect("write");
    std::fs::write(split.join(SCENES_FILE), scenes_to_jsonl(&pdm)).expect("write");
    let back = read_split(&split).expect("reads");
    assert_eq!(back.samples, samples);
    assert_eq!(back.scenes, pdm);
    // 192×108 is below min_pixels, so smart_resize scales it up by √(65536 / 20736): 352×192.
    let grid = PatchGrid::for_image(192, 108).expect("grid");
    assert_eq!(
        (
            grid.resized_width,
            grid.resized_height,
            grid.rows,
            grid.cols
        ),
        (352, 192, 6, 11)
    );
}

#[test]
fn scene_drawables_cover_actors_and_lights() {
    let w = generate(5);
    let sim = simulate(&w.plan, &w.actors, &w.ego);
    let poses: Vec<Pose> = sim.actors.iter().map(|t| t[T0_INDEX].pose).collect();
    let d = scene_drawables(&w.map, &w.plan, &w.actors, &poses, 0.0);
    assert_eq!(d.len(), w.actors.len() + w.map.lights.len());
}

proptest::proptest! {
    /// Projecting a ground point and casting the pixel's ray back to the ground returns it,
    /// for any ego pose and any point ahead of the camera.
    #[test]
    fn ground_projection_round_trip(
        ex in -500.0..500.0f64, ey in -500.0..500.0f64, eh in -3.0..3.0f64,
        ahead in 2.0..120.0f64, left in -40.0..40.0f64,
    ) {
        let ego = Pose::new(ex, ey, eh);
        let cam = Camera::new(512, 288, ego);
        let p = ego.apply(focusdrive_world::geometry::V2::new(focusdrive_world::camera::MOUNT_X + ahead, left));
        let (u, v) = cam.project(cam.to_camera((p.x, p.y, 0.0)));
        let g = cam.ground_point(u, v).expect("below the horizon");
        proptest::prop_assert!(g.dist(p) < 1e-6 * (1.0 + ahead), "{g:?} vs {p:?}");
    }

    /// `relative` undoes `compose` for any two poses.
    #[test]
    fn pose_compose_relative_inverse(ax in -1e3..1e3f64, ay in -1e3..1e3f64, ah in -3.0..3.0f64,
                                     bx in -1e3..1e3f64, by in -1e3..1e3f64, bh in -3.0..3.0f64) {
        let (a, b) = (Pose::new(ax, ay, ah), Pose::new(bx, by, bh));
        let back = a.compose(a.relative(b));
        proptest::prop_assert!((back.x - b.x).abs() < 1e-9 && (back.y - b.y).abs() < 1e-9);
        proptest::prop_assert!(focusdrive_world::geometry::wrap_angle(back.heading - b.heading).abs() < 1e-9);
    }
}
