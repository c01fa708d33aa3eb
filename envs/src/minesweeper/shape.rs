//! The hidden structure: a set of cells given as ASCII art, and its rotations.

/// A shape: the cells marked `#` in its ASCII art, normalised so the bounding
/// box starts at (0, 0).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Shape {
    cells: Vec<(usize, usize)>,
    height: usize,
    width: usize,
}

impl Shape {
    /// Parse rows of `#` (structure) and `.` (free). The message names the
    /// problem: empty, ragged, an unknown character, or no `#` at all.
    pub fn parse(rows: &[String]) -> Result<Shape, String> {
        if rows.is_empty() {
            return Err(
                "board.shape is empty: give rows of '#' and '.', e.g. [\"#.#\", \"###\", \"#.#\"]".into()
            );
        }
        let width = rows[0].chars().count();
        let mut cells = Vec::new();
        for (r, line) in rows.iter().enumerate() {
            let n = line.chars().count();
            if n != width {
                return Err(format!(
                    "board.shape is ragged: row {r} {line:?} has {n} cells, row 0 has {width}"
                ));
            }
            for (c, ch) in line.chars().enumerate() {
                match ch {
                    '#' => cells.push((r, c)),
                    '.' => {}
                    other => {
                        return Err(format!(
                            "board.shape row {r} {line:?}: unknown character {other:?} (use '#' and '.')"
                        ))
                    }
                }
            }
        }
        if cells.is_empty() || width == 0 {
            return Err("board.shape has no '#' cell: the structure must have at least one mine".into());
        }
        Ok(Shape::normalised(cells))
    }

    fn normalised(mut cells: Vec<(usize, usize)>) -> Shape {
        let r0 = cells.iter().map(|c| c.0).min().unwrap_or(0);
        let c0 = cells.iter().map(|c| c.1).min().unwrap_or(0);
        for c in &mut cells {
            c.0 -= r0;
            c.1 -= c0;
        }
        cells.sort_unstable();
        let height = cells.iter().map(|c| c.0).max().map_or(0, |m| m + 1);
        let width = cells.iter().map(|c| c.1).max().map_or(0, |m| m + 1);
        Shape { cells, height, width }
    }

    /// The shape rotated clockwise by `degrees` (0, 90, 180 or 270).
    pub fn rotated(&self, degrees: u32) -> Shape {
        let mut s = self.clone();
        for _ in 0..(degrees / 90) % 4 {
            let h = s.height;
            let cells = s.cells.iter().map(|&(r, c)| (c, h - 1 - r)).collect();
            s = Shape::normalised(cells);
        }
        s
    }

    pub fn cells(&self) -> &[(usize, usize)] {
        &self.cells
    }
    pub fn height(&self) -> usize {
        self.height
    }
    pub fn width(&self) -> usize {
        self.width
    }
    pub fn len(&self) -> usize {
        self.cells.len()
    }
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn h() -> Vec<String> {
        vec!["#.#".into(), "###".into(), "#.#".into()]
    }

    #[test]
    fn h_rotations() {
        let s = Shape::parse(&h()).unwrap();
        assert_eq!(s.len(), 7);
        assert_eq!(s.rotated(180), s);
        let r = s.rotated(90);
        assert_ne!(r, s);
        assert_eq!(r.cells(), &[(0, 0), (0, 1), (0, 2), (1, 1), (2, 0), (2, 1), (2, 2)]);
        assert_eq!(s.rotated(360), s);
    }

    #[test]
    fn l_shape_bbox() {
        let s = Shape::parse(&["#..".into(), "###".into()]).unwrap();
        let r = s.rotated(90);
        assert_eq!((r.height(), r.width()), (3, 2));
    }

    #[test]
    fn bad_shapes() {
        assert!(Shape::parse(&[]).unwrap_err().contains("empty"));
        assert!(Shape::parse(&["#.".into(), "#".into()]).unwrap_err().contains("ragged"));
        assert!(Shape::parse(&["...".into()]).unwrap_err().contains("no '#'"));
        assert!(Shape::parse(&["#x".into()]).unwrap_err().contains("'x'"));
    }
}
