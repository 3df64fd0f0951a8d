//! Text in a bitmap font: the public-domain 8×8 glyphs of the `font8x8` crate, scaled by
//! whole numbers.
//!
//! What it is: [`draw_text`] prints a string glyph after glyph, [`GLYPH`]·scale px per
//! character, from its top-left corner; [`Charset`] says which characters have a glyph of
//! their own (the others print as `?`): Basic Latin (legends, chart labels), or Basic Latin
//! with Greek and Latin-1 (the annotation chart's labels, e.g. κ or é). Pixels off the image
//! are skipped.
//! What it is not: text layout (no kerning, wrapping or measuring beyond fixed widths) or
//! anti-aliased type.

use font8x8::UnicodeFonts;
use image::{Rgb, RgbImage};

/// Side of one glyph at scale 1, px.
pub const GLYPH: u32 = 8;

/// Which characters [`draw_text_in`] draws with their own glyph; the others print as `?`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Charset {
    /// Basic Latin (U+0000–U+007F).
    #[default]
    BasicLatin,
    /// Basic Latin, Greek (U+0390–U+03C9) and Latin-1 Supplement (U+00A0–U+00FF).
    WithGreekAndLatin1,
}

/// The glyph of `c` in `charset` (eight rows, bit 0 the leftmost pixel), `?`'s for a
/// character without one.
pub fn glyph(c: char, charset: Charset) -> [u8; 8] {
    let own = match charset {
        Charset::BasicLatin => font8x8::BASIC_FONTS.get(c),
        Charset::WithGreekAndLatin1 => font8x8::BASIC_FONTS
            .get(c)
            .or_else(|| font8x8::GREEK_FONTS.get(c))
            .or_else(|| font8x8::LATIN_FONTS.get(c)),
    };
    own.or_else(|| font8x8::BASIC_FONTS.get('?'))
        .unwrap_or_default()
}

/// Draws `text` in Basic Latin (see [`draw_text_in`]).
pub fn draw_text(img: &mut RgbImage, x: u32, y: u32, text: &str, scale: u32, colour: [u8; 3]) {
    draw_text_in(img, x, y, text, scale, colour, Charset::BasicLatin);
}

/// Draws `text` with its top-left corner at (`x`, `y`), each glyph [`GLYPH`]·`scale` px
/// square, characters without a glyph in `charset` as `?`; pixels off the image are skipped.
pub fn draw_text_in(
    img: &mut RgbImage,
    x: u32,
    y: u32,
    text: &str,
    scale: u32,
    colour: [u8; 3],
    charset: Charset,
) {
    for (i, ch) in text.chars().enumerate() {
        let x0 = x + i as u32 * GLYPH * scale;
        for (row, bits) in glyph(ch, charset).iter().enumerate() {
            for col in 0..GLYPH {
                // Bit 0 is the leftmost pixel of a row.
                if bits & (1 << col) == 0 {
                    continue;
                }
                for dy in 0..scale {
                    for dx in 0..scale {
                        let (px, py) = (x0 + col * scale + dx, y + row as u32 * scale + dy);
                        if px < img.width() && py < img.height() {
                            img.put_pixel(px, py, Rgb(colour));
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_draws_the_glyph_bits_left_to_right() {
        let mut img = RgbImage::new(40, 10);
        draw_text(&mut img, 1, 1, "I", 1, [255, 255, 255]);
        // font8x8's `I`: rows 0x1E, 0x0C × 5, 0x1E, 0x00 (bit 0 = leftmost pixel).
        let row = |y: u32| {
            (0..8)
                .filter(|&x| img.get_pixel(1 + x, 1 + y).0[0] == 255)
                .collect::<Vec<u32>>()
        };
        assert_eq!(row(0), vec![1, 2, 3, 4]);
        assert_eq!(row(1), vec![2, 3]);
        assert_eq!(row(7), Vec::<u32>::new());
        // Off the image: nothing drawn, no panic.
        draw_text(&mut img, 36, 5, "WW", 2, [255, 0, 0]);
    }

    #[test]
    fn greek_and_latin_1_have_glyphs_only_in_the_wider_charset() {
        let question = glyph('?', Charset::BasicLatin);
        assert!(glyph('A', Charset::BasicLatin).iter().any(|b| *b != 0));
        assert!(glyph(' ', Charset::WithGreekAndLatin1)
            .iter()
            .all(|b| *b == 0));
        for c in ['κ', 'é'] {
            assert_eq!(glyph(c, Charset::BasicLatin), question, "{c}");
            let wide = glyph(c, Charset::WithGreekAndLatin1);
            assert!(wide != question && wide.iter().any(|b| *b != 0), "{c}");
        }
        assert_eq!(glyph('→', Charset::WithGreekAndLatin1), question);
    }
}
