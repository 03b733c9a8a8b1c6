//! The controllers in closed loop with the simulated rover (servo lag, 2° steering bias, 5 % slip,
//! quantised commands, localisation noise): each stage of the tracker triggers where it should
//! under forced deviations, a manoeuvre never collides, a reverse segment is driven in reverse,
//! and the baselines follow an easy path.

use std::sync::Arc;

use super::{Episode, Localise, Outcome, Push, run};
use merlin_bridge::SimConfig;
use merlin_interfaces::TrajectoryPoint;
use merlin_planner::model::advance;
use merlin_planner::{Goal, Planner, Problem, Robot, State};
use merlin_tracking::baselines::{OpenLoop, PurePursuit, Stanley};
use merlin_tracking::*;
use merlin_world::{Bounds, CollisionChecker, Obstacle, Scene, World};
use proptest::prelude::*;

fn config() -> TrackerConfig {
    merlin_presets::node_table(None, "tracking", merlin_presets::TRACKING).unwrap()
}

/// A trajectory driven by the model: (speed, steering angle, duration) pieces, 0.02 s apart.
fn trajectory(pieces: &[(f64, f64, f64)]) -> Vec<TrajectoryPoint> {
    let robot = Robot::merlin();
    let (mut s, mut t, dt) = (State::new(0.0, 0.0, 0.0, 0.0), 0.0, 0.02);
    let mut out = Vec::new();
    let mut last_dir = 0.0;
    for &(v, phi, dur) in pieces {
        s.phi = phi;
        let n = (dur / dt).round() as usize;
        for _ in 0..n {
            let cusp = last_dir != 0.0 && v.signum() != last_dir;
            last_dir = v.signum();
            out.push(TrajectoryPoint { t, x: s.x, y: s.y, theta: s.theta, phi: s.phi, v, vs: 0.0, cusp });
            s = advance(s, v, 0.0, dt, robot.wheelbase, robot.max_steer);
            t += dt;
        }
    }
    let last = *out.last().unwrap();
    out.push(TrajectoryPoint { t, x: s.x, y: s.y, theta: s.theta, phi: s.phi, cusp: false, ..last });
    out
}

/// An open world with `obstacles` (x from −5 to 25, y from −8 to 8).
fn world(obstacles: Vec<Obstacle>) -> Arc<World> {
    let scene = Scene { bounds: Bounds { xmin: -5.0, ymin: -8.0, xmax: 25.0, ymax: 8.0 }, obstacles };
    Arc::new(World::from_scene(&scene, Some(0.05)).unwrap())
}

/// Drives `points` with `ctrl` to their end (within 0.1 m); replans come from the planner.
fn drive(ctrl: &mut dyn Controller, points: Vec<TrajectoryPoint>, world: &Arc<World>, pushes: Vec<Push>) -> Outcome {
    drive_on(ctrl, points, world, pushes, None)
}

/// [`drive`], on the localisation's estimate with `localise`.
fn drive_on(
    ctrl: &mut dyn Controller,
    points: Vec<TrajectoryPoint>,
    world: &Arc<World>,
    pushes: Vec<Push>,
    localise: Option<&Localise>,
) -> Outcome {
    let robot = Robot::merlin();
    let truth = CollisionChecker::new(world.clone(), robot.footprint);
    let last = *points.last().unwrap();
    let ep = Episode {
        robot: &robot,
        sim: SimConfig::default(),
        truth: &truth,
        goal: Goal { x: last.x, y: last.y, theta: last.theta, pos_tol: 0.1, yaw_tol: None },
        start: State::new(points[0].x, points[0].y, points[0].theta, points[0].phi),
        points,
        rate_hz: config().rate_hz,
        time_limit: 120.0,
        pushes,
        localise,
    };
    // replans by the real planner on the same world
    let planner = Planner::new(
        robot.clone(),
        merlin_presets::planner("default", None).unwrap(),
        CollisionChecker::new(world.clone(), robot.collision_footprint()),
    )
    .unwrap();
    let goal = Goal { pos_tol: 0.25, yaw_tol: Some(0.3), ..ep.goal };
    let mut replan = |s: State| -> Option<Vec<TrajectoryPoint>> {
        let out = planner.plan(&Problem { start: s, goal }, 7);
        out.result.ok().map(|t| merlin_planning::to_points(&t.samples(&robot, planner.config().dt)))
    };
    run(ctrl, &ep, &mut replan)
}

fn three_stage(world: &Arc<World>) -> Tracker {
    let robot = Robot::merlin();
    let mut t = Tracker::new(config(), Vehicle::of(&robot));
    t.set_map(Arc::new(CollisionChecker::new(world.clone(), robot.collision_footprint())));
    t
}

fn straight() -> Vec<TrajectoryPoint> {
    trajectory(&[(0.8, 0.0, 15.0)])
}

#[test]
fn stage_1_follows_a_curve_despite_bias_and_slip_and_stops_at_the_end() {
    let w = world(Vec::new());
    let r = drive(&mut three_stage(&w), trajectory(&[(0.8, 0.0, 2.0), (0.8, 0.3, 3.0), (0.8, -0.2, 2.0)]), &w, Vec::new());
    assert!(r.reached, "reached the end: {r:?}");
    assert!(r.max_cte < 0.1, "cross-track stays small: {}", r.max_cte);
    assert!(r.a_s < 0.06, "stops at the last point: {}", r.a_s);
    assert_eq!((r.corrections, r.replans), (0, 0), "stage 1 alone");
    assert_eq!(r.reversed, 0.0);
}

#[test]
fn on_the_particle_filter_the_rover_follows_a_curve_where_odometry_alone_drifts_away() {
    let boxes = [(-2.0, 4.0), (4.0, 5.0), (6.0, -4.0), (-3.0, -4.0), (9.0, 2.0), (1.0, -3.5)];
    let w = world(boxes.iter().map(|&(cx, cy)| Obstacle::Rect { cx, cy, w: 1.0, h: 1.0, angle: 0.3 }).collect());
    let l = Localise { cfg: merlin_localisation::LocalisationConfig::default(), map: w.to_grid(0.05).unwrap(), global: false };
    let points = trajectory(&[(0.8, 0.0, 2.0), (0.8, 0.3, 3.0), (0.8, -0.2, 2.0)]);
    let r = drive_on(&mut three_stage(&w), points, &w, Vec::new(), Some(&l));
    let loc = r.localisation.clone().expect("the filter was in the loop");
    let said = format!("rms {:.3} m, heading {:.3} rad, odometry max {:.2} m", loc.rms, loc.heading_rms, loc.odom_max);
    assert!(r.reached && !r.collided, "reached the end on the estimate: A_S {:.2} m, collided {}, {said}", r.a_s, r.collided);
    assert!(r.max_cte < 0.1, "cross-track stays small: {}", r.max_cte);
    assert!(loc.rms < 0.05 && loc.heading_rms < 0.035, "{said}");
    assert!(loc.odom_max > 0.3, "odometry alone drifts (bias and slip): {said}");
    assert!(loc.converged_after == Some(0.0), "localised from the initial pose on: {:?}", loc.converged_after);
}

#[test]
fn a_reverse_segment_is_driven_in_reverse_and_its_cusp_stopped_at() {
    let w = world(Vec::new());
    let r = drive(&mut three_stage(&w), trajectory(&[(0.6, 0.0, 2.0), (-0.4, 0.25, 3.0)]), &w, Vec::new());
    assert!(r.reached, "reached the end of the reverse segment: {r:?}");
    assert!(r.reversed > 1.0, "the reverse part was driven backwards: {} m", r.reversed);
    assert!(r.max_cte < 0.1, "cross-track stays small in reverse too: {}", r.max_cte);
    assert!(r.a_s < 0.06, "{}", r.a_s);
    assert_eq!((r.corrections, r.replans), (0, 0));
}

#[test]
fn a_small_push_is_corrected_by_stage_1() {
    let w = world(Vec::new());
    let r = drive(&mut three_stage(&w), straight(), &w, vec![Push { at: 3.0, dx: 0.0, dy: 0.12, dtheta: 0.0 }]);
    assert!(r.reached, "{r:?}");
    assert_eq!((r.corrections, r.replans), (0, 0), "below the stage-2 threshold");
    assert!(r.max_cte > 0.1, "the push was felt: {}", r.max_cte);
}

#[test]
fn a_larger_push_starts_a_manoeuvre_that_rejoins_the_path() {
    let w = world(Vec::new());
    let mut tr = three_stage(&w);
    let r = drive(&mut tr, straight(), &w, vec![Push { at: 3.0, dx: 0.0, dy: 0.5, dtheta: 0.6 }]);
    assert!(r.reached, "{r:?}");
    assert_eq!(r.corrections, 1, "one manoeuvre");
    assert_eq!(r.replans, 0, "no replan");
    assert!(r.phases.contains(&Phase::Correcting), "{:?}", r.phases);
    assert!(!r.collided);
    assert!(r.a_s < 0.06, "{}", r.a_s);
}

#[test]
fn a_deviation_no_manoeuvre_can_fix_asks_for_a_replan_and_the_robot_resumes() {
    // manoeuvres limited to a metre: none brings the robot back from half a metre off
    let w = world(Vec::new());
    let cfg = TrackerConfig { correction: config::CorrectionConfig { max_length: 1.0, ..config().correction }, ..config() };
    let robot = Robot::merlin();
    let mut tr = Tracker::new(cfg, Vehicle::of(&robot));
    tr.set_map(Arc::new(CollisionChecker::new(w.clone(), robot.collision_footprint())));
    let r = drive(&mut tr, straight(), &w, vec![Push { at: 3.0, dx: 0.0, dy: 0.5, dtheta: 0.3 }]);
    assert_eq!((r.corrections, r.replans), (0, 1), "stage 3 at once: {r:?}");
    assert!(tr.replan_reason().contains("no collision-free manoeuvre"), "{}", tr.replan_reason());
    assert!(r.phases.windows(2).any(|w| w == [Phase::Replanning, Phase::Following]), "resumed: {:?}", r.phases);
    assert!(r.finished && !r.collided && r.a_s < 0.25, "followed the new trajectory to the goal: {r:?}");
}

#[test]
fn pushed_to_face_a_wall_the_robot_gets_back_without_touching_it() {
    // a wall along the path's left, 0.8 m from it; the robot is turned toward it
    let wall = Obstacle::Rect { cx: 10.0, cy: 1.05, w: 30.0, h: 0.5, angle: 0.0 };
    let w = world(vec![wall]);
    let r = drive(&mut three_stage(&w), straight(), &w, vec![Push { at: 3.0, dx: 0.0, dy: 0.2, dtheta: 1.2 }]);
    assert!(r.corrections + r.replans >= 1, "stage 2 or 3: {r:?}");
    assert!(!r.collided, "{r:?}");
    assert!(r.finished && r.a_s < 0.25, "{r:?}");
}

#[test]
fn a_manoeuvre_that_is_left_asks_for_a_replan() {
    // pushed a second time while correcting: the manoeuvre's own error passes the stage-3 limit
    let w = world(Vec::new());
    let mut tr = three_stage(&w);
    let pushes = vec![Push { at: 3.0, dx: 0.0, dy: 0.5, dtheta: 0.0 }, Push { at: 3.5, dx: 0.0, dy: -1.0, dtheta: 0.0 }];
    let r = drive(&mut tr, straight(), &w, pushes);
    assert_eq!(r.corrections, 1, "{r:?}");
    assert!(r.replans >= 1, "{r:?}");
    assert!(tr.replan_reason().contains("left the correction manoeuvre"), "{}", tr.replan_reason());
    assert!(r.reached, "resumed on the new trajectory and reached the end: {r:?}");
}

#[test]
fn stage_3_holds_the_robot_still_and_asks_again_until_answered() {
    let cfg = TrackerConfig { correction: config::CorrectionConfig { max_per_trajectory: 0, ..config().correction }, ..config() };
    let mut tr = Tracker::new(cfg, Vehicle::of(&Robot::merlin()));
    tr.set_trajectory(straight());
    let inp = Input { x: 1.0, y: 1.0, theta: 0.0, phi: 0.1, dt: 0.02 };
    let first = tr.update(&inp);
    assert!(first.replan && first.phase == Phase::Replanning && first.speed == 0.0, "{first:?}");
    let cycles = (cfg.replan.retry / 0.02).ceil() as usize;
    let asks: Vec<bool> = (0..cycles + 1).map(|_| tr.update(&inp)).inspect(|o| assert_eq!(o.speed, 0.0)).map(|o| o.replan).collect();
    assert_eq!(asks.iter().filter(|&&a| a).count(), 1, "asked once more after {} s", cfg.replan.retry);
    assert_eq!(tr.counts().replans, 1, "a retry is not a new replan");
    tr.set_trajectory(straight());
    assert_eq!(tr.phase(), Phase::Following, "a new trajectory resumes");
}

#[test]
fn an_empty_trajectory_holds_still() {
    let mut tr = Tracker::new(config(), Vehicle::of(&Robot::merlin()));
    tr.set_trajectory(Vec::new());
    let out = tr.update(&Input { x: 0.0, y: 0.0, theta: 0.0, phi: 0.1, dt: 0.02 });
    assert_eq!((out.speed, out.phase), (0.0, Phase::Holding));
}

#[test]
fn without_a_map_no_manoeuvre_is_driven_blind() {
    let mut tr = Tracker::new(config(), Vehicle::of(&Robot::merlin()));
    tr.set_trajectory(straight());
    let out = tr.update(&Input { x: 1.0, y: 0.4, theta: 0.0, phi: 0.0, dt: 0.02 });
    assert!(out.replan, "{out:?}");
    assert!(tr.replan_reason().contains("no map"), "{}", tr.replan_reason());
}

#[test]
fn the_baselines_follow_an_easy_path_and_open_loop_drifts() {
    let w = world(Vec::new());
    let (cfg, v) = (config(), Vehicle::of(&Robot::merlin()));
    let path = trajectory(&[(0.8, 0.0, 2.0), (0.8, 0.3, 3.0), (0.8, -0.2, 2.0)]);
    let mut ctrls: Vec<Box<dyn Controller>> =
        vec![Box::new(PurePursuit::new(cfg, v, false)), Box::new(PurePursuit::new(cfg, v, true)), Box::new(Stanley::new(cfg, v))];
    for c in &mut ctrls {
        let r = drive(c.as_mut(), path.clone(), &w, Vec::new());
        assert!(r.reached, "{}: {r:?}", c.name());
        assert!(r.max_cte < 0.3, "{}: {}", c.name(), r.max_cte);
    }
    let ol = drive(&mut OpenLoop::new(&cfg), path.clone(), &w, Vec::new());
    let ts = drive(&mut three_stage(&w), path, &w, Vec::new());
    assert!(ol.a_s > 3.0 * ts.a_s && ol.a_s > 0.1, "open loop drifts with bias and slip: {} vs {}", ol.a_s, ts.a_s);
}

#[test]
fn the_baselines_drive_reverse_segments_too() {
    let w = world(Vec::new());
    let (cfg, v) = (config(), Vehicle::of(&Robot::merlin()));
    let path = trajectory(&[(0.6, 0.0, 2.0), (-0.4, 0.25, 3.0)]);
    for c in [&mut PurePursuit::new(cfg, v, false) as &mut dyn Controller, &mut Stanley::new(cfg, v)] {
        let r = drive(c, path.clone(), &w, Vec::new());
        assert!(r.finished && r.a_s < 0.2 && r.reversed > 1.0 && !r.collided, "{}: {r:?}", c.name());
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// Wherever a push near a wall leaves the robot, a manoeuvre it starts starts at the robot,
    /// ends on the trajectory, clears the map, and driven with the model mismatch never makes
    /// the true footprint touch the wall.
    #[test]
    fn a_manoeuvre_never_collides(dy in -0.45f64..0.45, dtheta in -0.9f64..0.9, at in 1.0f64..8.0) {
        let wall = Obstacle::Rect { cx: 10.0, cy: 0.95, w: 30.0, h: 0.5, angle: 0.0 };
        let w = world(vec![wall]);
        let robot = Robot::merlin();
        let checker = CollisionChecker::new(w.clone(), robot.collision_footprint());
        let points = straight();
        let mut r = path::Reference::new(points.clone());
        let p = points[(at / 0.02) as usize];
        let pose = (p.x, p.y + dy, p.theta + dtheta);
        prop_assume!(checker.is_valid(pose.0, pose.1, pose.2));
        r.locate(pose.0, pose.1, pose.2);
        if let Ok(m) = manoeuvre::plan(&r, pose, &Vehicle::of(&robot), &config().correction, Some(&checker)) {
            let (first, last, rejoin) = (m.points[0], *m.points.last().unwrap(), points[m.rejoin]);
            prop_assert!((first.x - pose.0).hypot(first.y - pose.1) < 1e-9);
            prop_assert!((last.x - rejoin.x).hypot(last.y - rejoin.y) < 0.01, "ends at the rejoin point");
            prop_assert!(path::wrap(last.theta - rejoin.theta).abs() < 0.01);
            prop_assert!(m.points.iter().all(|q| checker.is_valid(q.x, q.y, q.theta)));
        }
        let out = drive(&mut three_stage(&w), points, &w, vec![Push { at, dx: 0.0, dy, dtheta }]);
        prop_assert!(!out.collided, "{:?}", out);
    }
}
