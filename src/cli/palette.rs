//! A fixed palette for the frames of `animate`: at most 256 colours, so
//! that the GIF encoder stores every frame exactly. Given more colours
//! than that (the text's antialiasing alone has ~200 greys), the gif
//! crate quantises each frame anew with NeuQuant, which moves colours of
//! few pixels by tens of levels (the colour bar's yellow end came out as
//! the slider's orange) and lets colours flicker from frame to frame.
//!
//! Each pixel becomes the nearest palette colour (Euclidean distance in
//! RGB). The colours drawn on purpose are in the palette and stay exact;
//! antialiased edges and text move to the nearest grey of the ramp or
//! blend provided.

use std::collections::HashMap;

/// At most 256 colours, and the nearest of them to every colour met so far.
#[derive(Debug, Clone)]
pub struct Palette {
    colours: Vec<[u8; 3]>,
    nearest: HashMap<[u8; 3], [u8; 3]>,
}

impl Palette {
    /// The palette of `colours` in order, duplicates dropped, cut at 256.
    pub fn new(colours: impl IntoIterator<Item = [u8; 3]>) -> Self {
        let mut list: Vec<[u8; 3]> = Vec::new();
        for c in colours {
            if list.len() < 256 && !list.contains(&c) {
                list.push(c);
            }
        }
        Palette {
            colours: list,
            nearest: HashMap::new(),
        }
    }

    /// The palette colour nearest to `c` (itself if it is one).
    pub fn nearest(&mut self, c: [u8; 3]) -> [u8; 3] {
        let colours = &self.colours;
        *self.nearest.entry(c).or_insert_with(|| {
            let d = |p: &[u8; 3]| -> i32 {
                (0..3)
                    .map(|k| (i32::from(p[k]) - i32::from(c[k])).pow(2))
                    .sum()
            };
            colours.iter().copied().min_by_key(d).unwrap_or(c)
        })
    }

    /// Maps an RGB buffer (3 bytes a pixel) onto the palette in place.
    pub fn apply(&mut self, rgb: &mut [u8]) {
        // Runs of one colour (the white background) are the common case.
        let mut last = None;
        for px in rgb.chunks_exact_mut(3) {
            let c = [px[0], px[1], px[2]];
            let to = match last {
                Some((from, to)) if from == c => to,
                _ => {
                    let to = self.nearest(c);
                    last = Some((c, to));
                    to
                }
            };
            px.copy_from_slice(&to);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Any picture maps to colours of the palette only; a palette colour
    /// maps to itself; a colour between two goes to the closer one.
    #[test]
    fn pixels_go_to_the_nearest_palette_colour() {
        let mut p = Palette::new([[255, 255, 255], [0, 0, 0], [235, 140, 35], [0, 0, 0]]);
        assert_eq!(p.colours.len(), 3);
        let mut img: Vec<u8> = (0..=255u8).flat_map(|v| [v, v / 2, 255 - v]).collect();
        img.extend([235, 140, 35, 250, 250, 250, 10, 10, 10, 220, 130, 50]);
        p.apply(&mut img);
        let kept: Vec<[u8; 3]> = img.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
        assert!(kept.iter().all(|c| p.colours.contains(c)));
        let n = kept.len();
        assert_eq!(
            kept[n - 4..],
            [[235, 140, 35], [255, 255, 255], [0, 0, 0], [235, 140, 35]]
        );
        assert_eq!(
            Palette::new((0..300u32).map(|i| [i as u8, (i / 256) as u8, 0]))
                .colours
                .len(),
            256
        );
    }
}
