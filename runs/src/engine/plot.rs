//! Line plots with confidence bands, as SVG and as PNG. PNG text is drawn
//! with ab_glyph from the bundled DejaVu Sans, so nothing depends on system
//! font libraries.

use crate::engine::canvas::{hex, Canvas, Rgb};
use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
use std::fmt::Write as _;

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// One line: points `(x, mean, low, high)`; the band is drawn where low < high.
#[derive(Clone, Debug)]
pub struct Series {
    pub name: String,
    pub color: Rgb,
    pub dashed: bool,
    pub points: Vec<(f64, f64, f64, f64)>,
}

/// One panel.
#[derive(Clone, Debug)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
}

/// Panels on a grid.
#[derive(Clone, Debug)]
pub struct Figure {
    pub title: String,
    pub columns: usize,
    pub panels: Vec<Panel>,
}

/// A colour per series index (colour-blind safe, Okabe–Ito).
pub fn palette(i: usize) -> Rgb {
    const P: [Rgb; 10] = [
        [0, 114, 178],
        [213, 94, 0],
        [0, 158, 115],
        [204, 121, 167],
        [230, 159, 0],
        [86, 180, 233],
        [80, 80, 80],
        [136, 34, 85],
        [153, 153, 51],
        [17, 119, 51],
    ];
    P[i % P.len()]
}

const PW: f64 = 460.0;
const PH: f64 = 300.0;
const ML: f64 = 62.0;
const MR: f64 = 16.0;
const MT: f64 = 34.0;
const MB: f64 = 46.0;
const HEAD: f64 = 34.0;
const LEGEND_ROW: f64 = 18.0;

/// "Nice" tick values covering [lo, hi].
fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = (hi - lo).max(1e-9);
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step =
        [1.0, 2.0, 2.5, 5.0, 10.0].iter().map(|m| m * mag).find(|s| span / s <= 6.0).unwrap_or(mag * 10.0);
    let (k0, k1) = ((lo / step - 1e-9).ceil() as i64, (hi / step + 1e-9).floor() as i64);
    (k0..=k1).map(|k| ((k as f64 * step) * 1e9).round() / 1e9).collect()
}

fn tick_label(v: f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{}", v.round() as i64)
    } else {
        let s = format!("{v:.2}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// The data range of a panel, padded a little.
fn ranges(p: &Panel) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for s in &p.series {
        for &(x, m, lo, hi) in &s.points {
            if !(x.is_finite() && m.is_finite()) {
                continue;
            }
            x0 = x0.min(x);
            x1 = x1.max(x);
            for v in [m, lo, hi] {
                if v.is_finite() {
                    y0 = y0.min(v);
                    y1 = y1.max(v);
                }
            }
        }
    }
    if !x0.is_finite() {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    if x1 - x0 < 1e-9 {
        x1 = x0 + 1.0;
    }
    let pad = (y1 - y0).max(1e-3) * 0.06;
    ((x0, x1), (y0 - pad, y1 + pad))
}

struct Frame {
    ox: f64,
    oy: f64,
    xr: (f64, f64),
    yr: (f64, f64),
}

impl Frame {
    fn x(&self, v: f64) -> f64 {
        self.ox + ML + (v - self.xr.0) / (self.xr.1 - self.xr.0) * (PW - ML - MR)
    }
    fn y(&self, v: f64) -> f64 {
        self.oy + MT + (1.0 - (v - self.yr.0) / (self.yr.1 - self.yr.0)) * (PH - MT - MB)
    }
}

fn legend_entries(f: &Figure) -> Vec<(String, Rgb, bool)> {
    let mut v: Vec<(String, Rgb, bool)> = Vec::new();
    for p in &f.panels {
        for s in &p.series {
            if !v.iter().any(|e| e.0 == s.name) {
                v.push((s.name.clone(), s.color, s.dashed));
            }
        }
    }
    v
}

fn size(f: &Figure) -> (f64, f64, usize) {
    let cols = f.columns.max(1);
    let rows = f.panels.len().div_ceil(cols);
    let legend = legend_entries(f).len().div_ceil(3);
    (cols as f64 * PW, HEAD + rows as f64 * PH + legend as f64 * LEGEND_ROW + 10.0, rows)
}

fn frames(f: &Figure) -> Vec<Frame> {
    let cols = f.columns.max(1);
    f.panels
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let (xr, yr) = ranges(p);
            Frame { ox: (i % cols) as f64 * PW, oy: HEAD + (i / cols) as f64 * PH, xr, yr }
        })
        .collect()
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// The figure as SVG.
pub fn svg(f: &Figure) -> String {
    let (w, h, _) = size(f);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="DejaVu Sans, sans-serif">"#
    );
    let _ = writeln!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="{}" y="22" font-size="{}" text-anchor="middle">{}</text>"#,
        w / 2.0,
        fitting_px(&f.title, 16.0, w - TITLE_MARGIN),
        esc(&f.title)
    );
    for (p, fr) in f.panels.iter().zip(frames(f)) {
        let (l, r, t, b) = (fr.ox + ML, fr.ox + PW - MR, fr.oy + MT, fr.oy + PH - MB);
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" font-size="13" text-anchor="middle">{}</text>"#,
            (l + r) / 2.0,
            fr.oy + 18.0,
            esc(&p.title)
        );
        for tv in ticks(fr.yr.0, fr.yr.1) {
            let y = fr.y(tv);
            let _ = writeln!(
                s,
                r##"<line x1="{l}" y1="{y:.1}" x2="{r}" y2="{y:.1}" stroke="#e4e4e4"/><text x="{}" y="{:.1}" font-size="11" text-anchor="end">{}</text>"##,
                l - 5.0,
                y + 4.0,
                tick_label(tv)
            );
        }
        for tv in ticks(fr.xr.0, fr.xr.1) {
            let x = fr.x(tv);
            let _ = writeln!(
                s,
                r##"<line x1="{x:.1}" y1="{b}" x2="{x:.1}" y2="{}" stroke="#444"/><text x="{x:.1}" y="{}" font-size="11" text-anchor="middle">{}</text>"##,
                b + 4.0,
                b + 16.0,
                tick_label(tv)
            );
        }
        let _ = writeln!(
            s,
            r##"<rect x="{l}" y="{t}" width="{}" height="{}" fill="none" stroke="#444"/>"##,
            r - l,
            b - t
        );
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" font-size="12" text-anchor="middle">{}</text>"#,
            (l + r) / 2.0,
            b + 34.0,
            esc(&p.x_label)
        );
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" font-size="12" text-anchor="middle" transform="rotate(-90 {} {})">{}</text>"#,
            fr.ox + 14.0,
            (t + b) / 2.0,
            fr.ox + 14.0,
            (t + b) / 2.0,
            esc(&p.y_label)
        );
        for se in &p.series {
            let pts: Vec<_> = se.points.iter().filter(|q| q.0.is_finite() && q.1.is_finite()).collect();
            let band: Vec<_> =
                pts.iter().filter(|q| q.2.is_finite() && q.3.is_finite() && q.3 > q.2).collect();
            if band.len() >= 2 {
                let mut d = String::new();
                for q in &band {
                    let _ = write!(d, "{:.1},{:.1} ", fr.x(q.0), fr.y(q.3));
                }
                for q in band.iter().rev() {
                    let _ = write!(d, "{:.1},{:.1} ", fr.x(q.0), fr.y(q.2));
                }
                let _ = writeln!(
                    s,
                    r#"<polygon points="{}" fill="{}" fill-opacity="0.18" stroke="none"/>"#,
                    d.trim_end(),
                    hex(se.color)
                );
            }
            let mut d = String::new();
            for q in &pts {
                let _ = write!(d, "{:.1},{:.1} ", fr.x(q.0), fr.y(q.1));
            }
            let dash = if se.dashed { r#" stroke-dasharray="6 4""# } else { "" };
            let _ = writeln!(
                s,
                r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="2"{dash}/>"#,
                d.trim_end(),
                hex(se.color)
            );
        }
    }
    let (_, h0, rows) = size(f);
    let _ = h0;
    let ly = HEAD + rows as f64 * PH;
    for (i, (name, c, dashed)) in legend_entries(f).iter().enumerate() {
        let x = 20.0 + (i % 3) as f64 * (w - 40.0) / 3.0;
        let y = ly + (i / 3) as f64 * LEGEND_ROW + 8.0;
        let dash = if *dashed { r#" stroke-dasharray="6 4""# } else { "" };
        let _ = writeln!(
            s,
            r#"<line x1="{x}" y1="{y}" x2="{}" y2="{y}" stroke="{}" stroke-width="2"{dash}/><text x="{}" y="{}" font-size="12">{}</text>"#,
            x + 28.0,
            hex(*c),
            x + 34.0,
            y + 4.0,
            esc(name)
        );
    }
    s.push_str("</svg>\n");
    s
}

/// Alpha-blend a pixel.
fn blend(cv: &mut Canvas, x: i64, y: i64, c: Rgb, a: f64) {
    if x < 0 || y < 0 || x as usize >= cv.width || y as usize >= cv.height {
        return;
    }
    let old = cv.pixel(x as usize, y as usize);
    let mut n = [0u8; 3];
    for k in 0..3 {
        n[k] = (f64::from(old[k]) * (1.0 - a) + f64::from(c[k]) * a).round() as u8;
    }
    cv.rect(x as usize, y as usize, 1, 1, n);
}

/// A line of width ~2 px, optionally dashed (6 on, 4 off).
fn line(
    cv: &mut Canvas,
    (x0, y0): (f64, f64),
    (x1, y1): (f64, f64),
    c: Rgb,
    width: f64,
    dashed: bool,
    phase: &mut f64,
) {
    let len = ((x1 - x0).powi(2) + (y1 - y0).powi(2)).sqrt();
    let steps = (len * 2.0).ceil().max(1.0) as usize;
    for i in 0..=steps {
        let t = i as f64 / steps as f64;
        let d = *phase + t * len;
        if dashed && d % 10.0 > 6.0 {
            continue;
        }
        let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
        let r = width / 2.0;
        for yy in (y - r).floor() as i64..=(y + r).ceil() as i64 {
            for xx in (x - r).floor() as i64..=(x + r).ceil() as i64 {
                let dist = ((xx as f64 - x).powi(2) + (yy as f64 - y).powi(2)).sqrt();
                let a = (r + 0.5 - dist).clamp(0.0, 1.0);
                if a > 0.0 {
                    blend(cv, xx, yy, c, a);
                }
            }
        }
    }
    *phase += len;
}

/// The font size, `px` or smaller (to a tenth, not below 9), at which `s`
/// is at most `max` pixels wide: a long figure title shrinks instead of
/// running off the canvas.
pub fn fitting_px(s: &str, px: f32, max: f64) -> f32 {
    let font = FontRef::try_from_slice(FONT).expect("the bundled font parses");
    let scaled = font.as_scaled(PxScale::from(px));
    let width: f32 = s.chars().map(|ch| scaled.h_advance(font.glyph_id(ch))).sum();
    if f64::from(width) <= max {
        px
    } else {
        ((px * max as f32 / width * 10.0).floor() / 10.0).max(9.0)
    }
}

/// Text with its left edge at `x` and baseline at `y`; `anchor` 0 left, 0.5 centre, 1 right.
pub fn text(cv: &mut Canvas, s: &str, x: f64, y: f64, px: f32, anchor: f64, c: Rgb) {
    let font = FontRef::try_from_slice(FONT).expect("the bundled font parses");
    let scaled = font.as_scaled(PxScale::from(px));
    let width: f32 = s.chars().map(|ch| scaled.h_advance(font.glyph_id(ch))).sum();
    let mut pen = x as f32 - width * anchor as f32;
    for ch in s.chars() {
        let id = font.glyph_id(ch);
        let g = id.with_scale_and_position(PxScale::from(px), ab_glyph::point(pen, y as f32));
        if let Some(o) = font.outline_glyph(g) {
            let bb = o.px_bounds();
            o.draw(|gx, gy, cov| {
                blend(cv, bb.min.x as i64 + gx as i64, bb.min.y as i64 + gy as i64, c, f64::from(cov));
            });
        }
        pen += scaled.h_advance(id);
    }
}

/// Pixels of the figure's width its title leaves free, both sides together.
const TITLE_MARGIN: f64 = 16.0;

/// The figure as a PNG canvas.
pub fn png(f: &Figure) -> Canvas {
    let (w, h, rows) = size(f);
    let mut cv = Canvas::new(w as usize, h as usize, [255, 255, 255]);
    let black = [30, 30, 30];
    text(&mut cv, &f.title, w / 2.0, 22.0, fitting_px(&f.title, 16.0, w - TITLE_MARGIN), 0.5, black);
    for (p, fr) in f.panels.iter().zip(frames(f)) {
        let (l, r, t, b) = (fr.ox + ML, fr.ox + PW - MR, fr.oy + MT, fr.oy + PH - MB);
        text(&mut cv, &p.title, (l + r) / 2.0, fr.oy + 18.0, 13.0, 0.5, black);
        let mut ph = 0.0;
        for tv in ticks(fr.yr.0, fr.yr.1) {
            let y = fr.y(tv);
            line(&mut cv, (l, y), (r, y), [228, 228, 228], 1.0, false, &mut ph);
            text(&mut cv, &tick_label(tv), l - 5.0, y + 4.0, 11.0, 1.0, black);
        }
        for tv in ticks(fr.xr.0, fr.xr.1) {
            let x = fr.x(tv);
            line(&mut cv, (x, b), (x, b + 4.0), [68, 68, 68], 1.0, false, &mut ph);
            text(&mut cv, &tick_label(tv), x, b + 16.0, 11.0, 0.5, black);
        }
        for (a, z) in [((l, t), (r, t)), ((r, t), (r, b)), ((r, b), (l, b)), ((l, b), (l, t))] {
            line(&mut cv, a, z, [68, 68, 68], 1.0, false, &mut ph);
        }
        text(&mut cv, &p.x_label, (l + r) / 2.0, b + 34.0, 12.0, 0.5, black);
        text(&mut cv, &p.y_label, l, t - 6.0, 12.0, 0.0, black);
        for se in &p.series {
            let pts: Vec<_> =
                se.points.iter().filter(|q| q.0.is_finite() && q.1.is_finite()).copied().collect();
            // Band: fill each pixel column between the interpolated low and high.
            let band: Vec<_> =
                pts.iter().filter(|q| q.2.is_finite() && q.3.is_finite() && q.3 > q.2).copied().collect();
            for wnd in band.windows(2) {
                let (a, z) = (wnd[0], wnd[1]);
                let (xa, xz) = (fr.x(a.0), fr.x(z.0));
                for px in xa.ceil() as i64..=xz.floor() as i64 {
                    let t = if xz > xa { (px as f64 - xa) / (xz - xa) } else { 0.0 };
                    let lo = fr.y(a.2 + t * (z.2 - a.2));
                    let hi = fr.y(a.3 + t * (z.3 - a.3));
                    for py in hi.ceil() as i64..=lo.floor() as i64 {
                        blend(&mut cv, px, py, se.color, 0.18);
                    }
                }
            }
            let mut phase = 0.0;
            for wnd in pts.windows(2) {
                line(
                    &mut cv,
                    (fr.x(wnd[0].0), fr.y(wnd[0].1)),
                    (fr.x(wnd[1].0), fr.y(wnd[1].1)),
                    se.color,
                    2.0,
                    se.dashed,
                    &mut phase,
                );
            }
        }
    }
    let ly = HEAD + rows as f64 * PH;
    for (i, (name, c, dashed)) in legend_entries(f).iter().enumerate() {
        let x = 20.0 + (i % 3) as f64 * (w - 40.0) / 3.0;
        let y = ly + (i / 3) as f64 * LEGEND_ROW + 8.0;
        let mut ph = 0.0;
        line(&mut cv, (x, y), (x + 28.0, y), *c, 2.0, *dashed, &mut ph);
        text(&mut cv, name, x + 34.0, y + 4.0, 12.0, 0.0, black);
    }
    cv
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fig() -> Figure {
        let s = Series {
            name: "MC-SVM dagger".into(),
            color: palette(0),
            dashed: false,
            points: (0..5)
                .map(|i| (i as f64, 0.5 + 0.1 * i as f64, 0.45 + 0.1 * i as f64, 0.55 + 0.1 * i as f64))
                .collect(),
        };
        let mut t = s.clone();
        t.name = "MC-SVM bc".into();
        t.dashed = true;
        Figure {
            title: "learning curves".into(),
            columns: 2,
            panels: vec![Panel {
                title: "success".into(),
                x_label: "round".into(),
                y_label: "rate".into(),
                series: vec![s, t],
            }],
        }
    }

    #[test]
    fn ticks_are_nice() {
        assert_eq!(ticks(0.0, 1.0), vec![0.0, 0.2, 0.4, 0.6, 0.8, 1.0]);
        assert_eq!(ticks(0.0, 9.0), vec![0.0, 2.0, 4.0, 6.0, 8.0]);
    }

    #[test]
    fn png_has_text_and_lines() {
        let cv = png(&fig());
        // The title is dark ink near the top centre.
        let dark = (0..cv.width).filter(|&x| (8..26).any(|y| cv.pixel(x, y)[0] < 100)).count();
        assert!(dark > 20, "title text drawn: {dark} dark columns");
        // The series colour appears.
        let blue =
            (0..cv.width * cv.height).filter(|&i| cv.pixel(i % cv.width, i / cv.width) == palette(0)).count();
        assert!(blue > 50, "{blue}");
        let s = svg(&fig());
        assert!(s.contains("stroke-dasharray") && s.contains("MC-SVM bc") && s.contains("<polygon"));
        assert!(s.contains(r#"y="22" font-size="16""#), "a short title keeps its size");
    }

    #[test]
    fn a_long_title_shrinks_to_fit_the_canvas() {
        let mut f = fig();
        f.columns = 1;
        f.title =
            "a sweep with a long name: success on larger boards (mean, 95% CI over 20 jobs per task)".into();
        let cv = png(&f);
        // No title ink in the outermost columns; the title is still drawn.
        let ink = |x: usize| (4..28).any(|y| cv.pixel(x, y)[0] < 100);
        assert!((0..4).chain(cv.width - 4..cv.width).all(|x| !ink(x)), "the title runs off the canvas");
        assert!((0..cv.width).filter(|&x| ink(x)).count() > 100);
        let px = fitting_px(&f.title, 16.0, cv.width as f64 - TITLE_MARGIN);
        assert!((9.0..16.0).contains(&px), "{px}");
        assert!(svg(&f).contains(&format!(r#"font-size="{px}""#)));
    }
}
