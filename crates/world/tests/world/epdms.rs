//! Scoring the world's logged human trajectories with `focusdrive-pdm`: the human drives
//! well (high EPDMS, also without NAVSIM's human filter) and constant velocity clearly worse.

use focusdrive_pdm::geometry::Se2;
use focusdrive_pdm::metrics::Version;
use focusdrive_pdm::prepare::PreparedScene;
use focusdrive_pdm::score::{ScoreOptions, Scorer};
use focusdrive_world::pdm_closed::pdm_closed;
use focusdrive_world::pdm_export::pdm_scene;
use focusdrive_world::scenario::generate;
use focusdrive_world::sim::simulate;

#[test]
fn human_scores_high_and_constant_velocity_lower() {
    let n = 40;
    let (mut human, mut human_unfiltered, mut cv) = (0.0, 0.0, 0.0);
    for seed in 0..n {
        let world = generate(seed);
        let sim = simulate(&world.plan, &world.actors, &world.ego);
        let closed = pdm_closed(&world, &sim, 0);
        let scene = pdm_scene(
            &world,
            &sim,
            0,
            &closed,
            &format!("{seed:016x}"),
            "log",
            1_000_000,
        );
        scene.validate().expect("valid scene");
        let human_poses = scene.human.clone().expect("human");
        let v = scene.ego.vx;
        let cv_poses: Vec<Se2> = (1..=8)
            .map(|k| Se2::new(v * 0.5 * k as f64, 0.0, 0.0))
            .collect();
        let scorer = Scorer::new(PreparedScene::new(scene).expect("prepares"));
        let opts = ScoreOptions::new(Version::V2);
        let h = scorer.score(&human_poses, opts).expect("scores");
        let c = scorer.score(&cv_poses, opts).expect("scores");
        let hu = h.unfiltered.aggregate(Version::V2, None);
        println!(
            "seed {seed} {:?}: human {:.3} (unfiltered {:.3} {:?}) cv {:.3} {:?}",
            world.kind, h.score, hu, h.unfiltered, c.score, c.unfiltered
        );
        human += h.score;
        human_unfiltered += hu;
        cv += c.score;
    }
    let (human, human_unfiltered, cv) =
        (human / n as f64, human_unfiltered / n as f64, cv / n as f64);
    println!("mean EPDMS: human {human:.3}, human unfiltered {human_unfiltered:.3}, constant velocity {cv:.3}");
    assert!(human >= 0.9, "human EPDMS {human}");
    assert!(
        human_unfiltered >= 0.9,
        "human EPDMS without the filter {human_unfiltered}"
    );
    assert!(cv < human - 0.1, "constant velocity {cv} vs human {human}");
}
