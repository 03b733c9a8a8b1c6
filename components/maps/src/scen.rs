//! MovingAI scenario files (`.scen`, `version 1`): one problem per line, tab-separated:
//! bucket, map file, map width, map height, start column, start row, goal column, goal row, and
//! the optimal octile path length in cells. Columns count from the left, rows from the top, as in
//! the `.map` file; [`Cell::centre`] turns a cell into metres in the frame of
//! [`crate::movingai::parse`] (origin at the bottom-left corner, y up).

use std::path::Path;

use crate::MapError;

/// A cell of a MovingAI grid: column from the left, row from the top.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cell {
    /// Column, 0 at the left.
    pub col: usize,
    /// Row, 0 at the top.
    pub row: usize,
}

impl Cell {
    /// The cell's centre [m] for a map `height` rows high with cells of `cell_size` metres (a
    /// row at or past `height` lies below the map, at negative y).
    pub fn centre(&self, height: usize, cell_size: f64) -> (f64, f64) {
        ((self.col as f64 + 0.5) * cell_size, (height as f64 - self.row as f64 - 0.5) * cell_size)
    }
}

/// One problem of a scenario file.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// Line in the file (1-based), to name the problem.
    pub line: usize,
    /// Bucket (problems of similar optimal length share one).
    pub bucket: u32,
    /// Map file, relative to the scenario file's folder.
    pub map: String,
    /// Map width [cells].
    pub width: usize,
    /// Map height [cells].
    pub height: usize,
    /// Start cell.
    pub start: Cell,
    /// Goal cell.
    pub goal: Cell,
    /// Optimal 8-connected path length [cells] (diagonal steps √2).
    pub optimal: f64,
}

/// Parses a scenario file's bytes; every error names the file, the line and the field.
pub fn parse(path: &Path, bytes: &[u8]) -> Result<Vec<Problem>, MapError> {
    let text = std::str::from_utf8(bytes).map_err(|e| MapError::invalid(path, "encoding", format!("not UTF-8: {e}")))?;
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, l)) if l.split_whitespace().collect::<Vec<_>>() == ["version", "1"] => {}
        Some((_, l)) => return Err(MapError::invalid(path, "line 1", format!("expected `version 1`, got {l:?}"))),
        None => return Err(MapError::invalid(path, "line 1", "empty file, expected `version 1`")),
    }
    let mut out = Vec::new();
    for (i, l) in lines {
        if l.trim().is_empty() {
            continue;
        }
        let n = i + 1;
        let f: Vec<&str> = l.split('\t').map(str::trim).collect();
        if f.len() != 9 {
            return Err(MapError::invalid(path, format!("line {n}"), format!("expected 9 tab-separated fields, got {}", f.len())));
        }
        let whole = |k: usize, name: &str| {
            f[k].parse::<usize>()
                .map_err(|_| MapError::invalid(path, format!("line {n} {name}"), format!("expected a whole number, got {:?}", f[k])))
        };
        let (width, height) = (whole(2, "width")?, whole(3, "height")?);
        if width == 0 || height == 0 {
            return Err(MapError::invalid(path, format!("line {n} width"), format!("map of {width} x {height} cells")));
        }
        let cell = |k: usize, what: &str| -> Result<Cell, MapError> {
            let c = Cell { col: whole(k, &format!("{what} column"))?, row: whole(k + 1, &format!("{what} row"))? };
            if c.col >= width || c.row >= height {
                return Err(MapError::invalid(
                    path,
                    format!("line {n} {what}"),
                    format!("cell ({}, {}) outside the {width} x {height} map", c.col, c.row),
                ));
            }
            Ok(c)
        };
        let optimal = f[8].parse::<f64>().ok().filter(|v| v.is_finite() && *v >= 0.0).ok_or_else(|| {
            MapError::invalid(path, format!("line {n} optimal length"), format!("expected a number >= 0, got {:?}", f[8]))
        })?;
        out.push(Problem {
            line: n,
            bucket: f[0]
                .parse()
                .map_err(|_| MapError::invalid(path, format!("line {n} bucket"), format!("expected a whole number, got {:?}", f[0])))?,
            map: f[1].to_string(),
            width,
            height,
            start: cell(4, "start")?,
            goal: cell(6, "goal")?,
            optimal,
        });
    }
    if out.is_empty() {
        return Err(MapError::invalid(path, "problems", "no problem lines after `version 1`"));
    }
    Ok(out)
}

/// `n` problems spread evenly over `all` (first and last included), so that a file sorted by
/// length gives short and long problems alike; all of them when `n` is at least their number.
pub fn spread(all: &[Problem], n: usize) -> Vec<Problem> {
    if n >= all.len() {
        return all.to_vec();
    }
    if n == 0 {
        return Vec::new();
    }
    if n == 1 {
        return vec![all[0].clone()];
    }
    (0..n).map(|i| all[i * (all.len() - 1) / (n - 1)].clone()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: &str) -> Result<Vec<Problem>, MapError> {
        parse(Path::new("t.scen"), s.as_bytes())
    }

    #[test]
    fn parses_problems_and_cell_centres() {
        let v = p("version 1\n0\tm.map\t4\t3\t0\t0\t3\t2\t3.41421356\n\n2\tm.map\t4\t3\t1\t2\t2\t0\t2\n").unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!(v[0].start, Cell { col: 0, row: 0 });
        assert_eq!(v[1].line, 4);
        assert_eq!(v[1].bucket, 2);
        // the top-left cell of a 3-row map with 0.5 m cells: x in [0, 0.5], y in [1.0, 1.5]
        assert_eq!(v[0].start.centre(3, 0.5), (0.25, 1.25));
        assert_eq!(v[0].goal.centre(3, 0.5), (1.75, 0.25));
    }

    #[test]
    fn errors_name_line_and_field() {
        let e = p("version 2\n").unwrap_err().to_string();
        assert!(e.contains("t.scen") && e.contains("line 1"), "{e}");
        let e = p("version 1\n0\tm.map\t4\t3\t9\t0\t3\t2\t1\n").unwrap_err().to_string();
        assert!(e.contains("line 2 start") && e.contains("outside"), "{e}");
        let e = p("version 1\n0\tm.map\t4\t3\t0\t0\t3\n").unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("9 tab-separated"), "{e}");
        let e = p("version 1\n0\tm.map\t4\t3\t0\t0\t3\t2\tNaN\n").unwrap_err().to_string();
        assert!(e.contains("optimal length"), "{e}");
        let e = p("version 1\n").unwrap_err().to_string();
        assert!(e.contains("no problem"), "{e}");
    }

    #[test]
    fn spread_keeps_first_and_last() {
        let v = p(&(0..10).fold("version 1\n".to_string(), |s, i| s + &format!("{i}\tm.map\t4\t3\t0\t0\t3\t2\t1\n"))).unwrap();
        let s = spread(&v, 4);
        assert_eq!(s.iter().map(|p| p.bucket).collect::<Vec<_>>(), vec![0, 3, 6, 9]);
        assert_eq!(spread(&v, 20).len(), 10);
    }
}
