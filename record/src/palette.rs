//! The colours of recordings: one per label, the same in every view, and the few fixed
//! ones the views share.

/// A stable colour per (normalised) label, so a label has the same colour in the
/// perceived graph, the imagined graph and the 3D view.
pub fn label_color(label: &str) -> rerun::Color {
    let mut h: u32 = 0x811c_9dc5;
    for b in label.bytes() {
        h ^= u32::from(b);
        h = h.wrapping_mul(0x0100_0193);
    }
    let hue = f64::from(h % 360) / 60.0;
    let (s, v) = (0.75, 0.95);
    let c = v * s;
    let x = c * (1.0 - ((hue % 2.0) - 1.0).abs());
    let (r, g, b) = match hue as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    let to = |f: f64| ((f + m) * 255.0).round() as u8;
    rerun::Color::from_rgb(to(r), to(g), to(b))
}

/// A colour from its red, green and blue bytes.
pub fn rgb(r: u8, g: u8, b: u8) -> rerun::Color {
    rerun::Color::from_rgb(r, g, b)
}

pub fn grey() -> rerun::Color {
    rgb(150, 150, 150)
}

pub fn white() -> rerun::Color {
    rgb(255, 255, 255)
}

pub fn green() -> rerun::Color {
    rgb(40, 220, 90)
}

pub fn orange() -> rerun::Color {
    rgb(255, 140, 0)
}

pub fn red() -> rerun::Color {
    rgb(235, 50, 50)
}

pub fn blue() -> rerun::Color {
    rgb(80, 160, 255)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn label_colours_are_stable_and_distinct() {
        assert_eq!(label_color("sofa"), label_color("sofa"));
        assert_ne!(label_color("sofa"), label_color("table"));
    }
}
