//! A picture of a plan: the map, the trajectory, and the footprint along it, as SVG.

use std::fmt::Write;

use merlin_planner::{Problem, Robot};
use merlin_world::world::Geometry;
use merlin_world::{Obstacle, World};

use crate::report::PlanReport;

/// Renders the world, the search tree (parent-child segments), the problem and the trajectory
/// of `rep` (y up).
pub fn render(world: &World, robot: &Robot, problem: &Problem, rep: &PlanReport, tree: &[[f64; 4]]) -> String {
    let b = world.bounds;
    let scale = 900.0 / b.width().max(b.height());
    let (w, h) = (b.width() * scale, b.height() * scale);
    let px = |x: f64| (x - b.xmin) * scale;
    let py = |y: f64| (b.ymax - y) * scale;
    let mut s = String::new();
    let _ = writeln!(s, r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.1} {h:.1}">"#);
    let _ = writeln!(s, r##"<rect width="100%" height="100%" fill="#ffffff" stroke="#333" stroke-width="2"/>"##);
    match &world.geometry {
        Geometry::Scene { obstacles, .. } => {
            for o in obstacles {
                match *o {
                    Obstacle::Rect { cx, cy, w: ow, h: oh, angle } => {
                        let _ = writeln!(
                            s,
                            r##"<rect x="{:.2}" y="{:.2}" width="{:.2}" height="{:.2}" fill="#555" transform="rotate({:.3} {:.2} {:.2})"/>"##,
                            px(cx) - ow * scale / 2.0,
                            py(cy) - oh * scale / 2.0,
                            ow * scale,
                            oh * scale,
                            -angle.to_degrees(),
                            px(cx),
                            py(cy)
                        );
                    }
                    Obstacle::Circle { cx, cy, r } => {
                        let _ = writeln!(s, r##"<circle cx="{:.2}" cy="{:.2}" r="{:.2}" fill="#555"/>"##, px(cx), py(cy), r * scale);
                    }
                }
            }
        }
        Geometry::Grid { grid, blocked, .. } => {
            let c = grid.resolution * scale;
            for r in 0..grid.height {
                for col in 0..grid.width {
                    if blocked[r * grid.width + col] {
                        let [x, y] = grid.cell_center(col, r);
                        let _ = writeln!(
                            s,
                            r##"<rect x="{:.2}" y="{:.2}" width="{c:.2}" height="{c:.2}" fill="#555"/>"##,
                            px(x) - c / 2.0,
                            py(y) - c / 2.0
                        );
                    }
                }
            }
        }
    }
    // the search tree, as straight segments parent to child
    for e in tree {
        let _ = writeln!(
            s,
            r##"<line x1="{:.2}" y1="{:.2}" x2="{:.2}" y2="{:.2}" stroke="#bbb" stroke-width="0.7"/>"##,
            px(e[0]),
            py(e[1]),
            px(e[2]),
            py(e[3])
        );
    }
    let poly: Vec<[f64; 2]> = robot.footprint.polygon();
    let every = (rep.trajectory.len() / 40).max(1);
    for p in rep.trajectory.iter().step_by(every) {
        let (sn, cs) = p.theta.sin_cos();
        let pts: Vec<String> =
            poly.iter().map(|q| format!("{:.2},{:.2}", px(p.x + cs * q[0] - sn * q[1]), py(p.y + sn * q[0] + cs * q[1]))).collect();
        let _ = writeln!(s, r##"<polygon points="{}" fill="none" stroke="#7aa6d8" stroke-width="1"/>"##, pts.join(" "));
    }
    let path: Vec<String> = rep.trajectory.iter().map(|p| format!("{:.2},{:.2}", px(p.x), py(p.y))).collect();
    let _ = writeln!(s, r##"<polyline points="{}" fill="none" stroke="#d62728" stroke-width="2.5"/>"##, path.join(" "));
    let g = &problem.goal;
    let _ = writeln!(
        s,
        r##"<circle cx="{:.2}" cy="{:.2}" r="{:.2}" fill="none" stroke="#2ca02c" stroke-width="2"/>"##,
        px(g.x),
        py(g.y),
        g.pos_tol * scale
    );
    let st = &problem.start;
    let _ = writeln!(s, r##"<circle cx="{:.2}" cy="{:.2}" r="5" fill="#1f77b4"/>"##, px(st.x), py(st.y));
    s.push_str("</svg>\n");
    s
}

/// One line of a [`line_chart`]: its legend, colour and points (x, y); non-finite points are
/// left out.
pub struct Series<'a> {
    /// Legend text.
    pub name: &'a str,
    /// SVG colour.
    pub color: &'a str,
    /// The points.
    pub points: Vec<(f64, f64)>,
}

/// A line chart of `series` with labelled axes and ticks, as SVG (for convergence and
/// cost-over-time plots in the README).
pub fn line_chart(title: &str, x_label: &str, y_label: &str, series: &[Series]) -> String {
    let (w, h, l, r, t, b) = (720.0, 420.0, 70.0, 20.0, 40.0, 50.0);
    let finite: Vec<(f64, f64)> =
        series.iter().flat_map(|s| s.points.iter().copied()).filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for (x, y) in &finite {
        (x0, x1, y0, y1) = (x0.min(*x), x1.max(*x), y0.min(*y), y1.max(*y));
    }
    if finite.is_empty() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 - x0 < 1e-12 {
        x1 = x0 + 1.0;
    }
    let pad = ((y1 - y0) * 0.05).max(1e-6);
    (y0, y1) = (y0 - pad, y1 + pad);
    let px = |x: f64| l + (x - x0) / (x1 - x0) * (w - l - r);
    let py = |y: f64| h - b - (y - y0) / (y1 - y0) * (h - t - b);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r##"<rect width="100%" height="100%" fill="#ffffff"/>"##);
    let _ = writeln!(s, r#"<text x="{}" y="24" text-anchor="middle" font-size="15">{}</text>"#, w / 2.0, xml(title));
    let _ = writeln!(s, r##"<rect x="{l}" y="{t}" width="{}" height="{}" fill="none" stroke="#333"/>"##, w - l - r, h - t - b);
    for i in 0..=5 {
        let (fx, fy) = (x0 + (x1 - x0) * i as f64 / 5.0, y0 + (y1 - y0) * i as f64 / 5.0);
        let _ = writeln!(s, r##"<line x1="{0:.1}" y1="{1}" x2="{0:.1}" y2="{2}" stroke="#ddd"/>"##, px(fx), t, h - b);
        let _ = writeln!(s, r#"<text x="{:.1}" y="{}" text-anchor="middle">{}</text>"#, px(fx), h - b + 16.0, tick(fx));
        let _ = writeln!(s, r##"<line x1="{l}" y1="{0:.1}" x2="{1}" y2="{0:.1}" stroke="#ddd"/>"##, py(fy), w - r);
        let _ = writeln!(s, r#"<text x="{}" y="{:.1}" text-anchor="end">{}</text>"#, l - 6.0, py(fy) + 4.0, tick(fy));
    }
    let _ = writeln!(s, r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#, (l + w - r) / 2.0, h - 12.0, xml(x_label));
    let _ = writeln!(
        s,
        r#"<text x="16" y="{0}" text-anchor="middle" transform="rotate(-90 16 {0})">{1}</text>"#,
        (t + h - b) / 2.0,
        xml(y_label)
    );
    for (k, se) in series.iter().enumerate() {
        let pts: Vec<String> =
            se.points.iter().filter(|p| p.0.is_finite() && p.1.is_finite()).map(|(x, y)| format!("{:.1},{:.1}", px(*x), py(*y))).collect();
        let _ = writeln!(s, r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="2"/>"#, pts.join(" "), se.color);
        let ly = t + 16.0 + 16.0 * k as f64;
        let _ = writeln!(
            s,
            r#"<line x1="{}" y1="{ly}" x2="{}" y2="{ly}" stroke="{}" stroke-width="2"/>"#,
            w - r - 190.0,
            w - r - 165.0,
            se.color
        );
        let _ = writeln!(s, r#"<text x="{}" y="{}">{}</text>"#, w - r - 160.0, ly + 4.0, xml(se.name));
    }
    s.push_str("</svg>\n");
    s
}

fn tick(v: f64) -> String {
    if v.abs() >= 100.0 || v == v.round() { format!("{v:.0}") } else { format!("{v:.3}").trim_end_matches('0').to_string() }
}

fn xml(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}
