//! The tracker in closed loop with the simulated rover (servo lag, 2° steering bias, 5 % slip,
//! quantised commands): it follows a curve, drives a reverse segment in reverse, stops at the
//! goal, and stops and asks for a replan when pushed off the path.

use super::*;
use merlin_bridge::{Actuation, SimConfig, SimVehicle};
use merlin_planner::model::advance;
use merlin_planner::{Robot, State};

fn config() -> TrackerConfig {
    merlin_presets::table(None, "tracking", "config/nodes/tracking.toml", include_str!("../../../config/nodes/tracking.toml")).unwrap()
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
    out
}

struct Run {
    reached: bool,
    max_cte: f64,
    reverse_cycles: usize,
    final_error: f64,
    replans: usize,
}

fn drive(points: Vec<TrajectoryPoint>, push_at: Option<usize>) -> Run {
    let robot = Robot::merlin();
    let cfg = config();
    let sim_cfg = SimConfig { odom_noise: 0.0, pose_noise: 0.0, heading_noise: 0.0, ..SimConfig::default() };
    let mut sim = SimVehicle::new(robot.clone(), sim_cfg, State::new(0.0, 0.0, 0.0, 0.0));
    let last = *points.last().unwrap();
    let mut tr = Tracker::new(cfg, Vehicle { wheelbase: robot.wheelbase, max_steer: robot.max_steer });
    tr.set_trajectory(points);
    let (mut max_cte, mut reverse_cycles, mut replans) = (0.0f64, 0, 0);
    let steps_per_cycle = (1.0 / cfg.rate_hz / sim.dt()).round() as usize;
    for cycle in 0..5000 {
        if push_at == Some(cycle) {
            // a shove sideways: the truth jumps 0.8 m left
            let mut s = sim.truth();
            s.y += 0.8;
            sim = SimVehicle::new(robot.clone(), sim_cfg, s);
        }
        let s = sim.localised();
        let out = tr.update(s.x, s.y, s.theta, s.phi, 1.0 / cfg.rate_hz);
        max_cte = max_cte.max(out.errors.cross_track.abs());
        if out.speed < 0.0 {
            reverse_cycles += 1;
        }
        replans += out.replan as usize;
        if tr.phase() != Phase::Following {
            break;
        }
        for _ in 0..steps_per_cycle {
            sim.step(Actuation { speed: out.speed, steer: out.steer });
        }
    }
    let t = sim.truth();
    Run { reached: tr.phase() == Phase::Reached, max_cte, reverse_cycles, final_error: (t.x - last.x).hypot(t.y - last.y), replans }
}

#[test]
fn follows_a_curve_despite_bias_and_slip_and_stops_at_the_end() {
    let r = drive(trajectory(&[(0.8, 0.0, 2.0), (0.8, 0.3, 3.0), (0.8, -0.2, 2.0)]), None);
    assert!(r.reached, "reached the end");
    assert!(r.max_cte < 0.15, "cross-track stays small: {}", r.max_cte);
    assert!(r.final_error < 0.1, "stops at the last point: {}", r.final_error);
    assert_eq!(r.reverse_cycles, 0);
}

#[test]
fn drives_a_reverse_segment_in_reverse() {
    let r = drive(trajectory(&[(0.6, 0.0, 2.0), (-0.4, 0.25, 3.0)]), None);
    assert!(r.reached, "reached the end of the reverse segment");
    assert!(r.reverse_cycles > 50, "the reverse part was driven backwards: {} cycles", r.reverse_cycles);
    assert!(r.max_cte < 0.15, "cross-track stays small in reverse too: {}", r.max_cte);
    assert!(r.final_error < 0.1, "{}", r.final_error);
}

#[test]
fn a_large_deviation_stops_and_asks_for_a_replan() {
    let r = drive(trajectory(&[(0.8, 0.0, 5.0)]), Some(50));
    assert!(!r.reached);
    assert_eq!(r.replans, 1, "one replan request");
}

#[test]
fn an_empty_trajectory_holds_still() {
    let mut tr = Tracker::new(config(), Vehicle { wheelbase: 0.3, max_steer: 0.5 });
    tr.set_trajectory(Vec::new());
    let out = tr.update(0.0, 0.0, 0.0, 0.1, 0.02);
    assert_eq!((out.speed, out.phase), (0.0, Phase::Holding));
}
