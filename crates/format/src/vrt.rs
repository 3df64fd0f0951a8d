//! Visual-reference tokens `<|VRT_n|>` as text.
//!
//! What it is: the printed form of a PaDT visual-reference token, where `n` is the
//! *local* merged-cell index of the current image, row-major over its merged patch grid
//! (`../shared/spec/qwen3vl-padt.md` §6.1: `<|VRT_k|>` = id `V + k`).
//! What it is not: token-id arithmetic (the model crate maps `n` to `V + n`).

/// The text that opens a visual-reference token.
pub const VRT_OPEN: &str = "<|VRT_";
/// The text that closes a visual-reference token.
pub const VRT_CLOSE: &str = "|>";

/// Formats the visual-reference token of merged cell `index` (row-major), e.g. `<|VRT_812|>`.
pub fn vrt_token(index: u32) -> String {
    format!("{VRT_OPEN}{index}{VRT_CLOSE}")
}

/// Finds the first well-formed `<|VRT_n|>` in `text`.
///
/// Returns the byte offset where the token starts, its byte length and `n`.
/// Malformed candidates (no digits, no closing `|>`, an index beyond `u32`) are skipped.
pub fn find_vrt(text: &str) -> Option<(usize, usize, u32)> {
    let mut from = 0;
    while let Some(rel) = text[from..].find(VRT_OPEN) {
        let start = from + rel;
        let digits_at = start + VRT_OPEN.len();
        let digits: &str = {
            let rest = &text[digits_at..];
            let end = rest
                .char_indices()
                .find(|(_, c)| !c.is_ascii_digit())
                .map_or(rest.len(), |(i, _)| i);
            &rest[..end]
        };
        let close_at = digits_at + digits.len();
        if !digits.is_empty() && text[close_at..].starts_with(VRT_CLOSE) {
            if let Ok(n) = digits.parse::<u32>() {
                return Some((start, close_at + VRT_CLOSE.len() - start, n));
            }
        }
        from = digits_at;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_token_after_malformed_ones() {
        let text = "a <|VRT_|> b <|VRT_12 c <|VRT_7|>.";
        let (start, len, n) = find_vrt(text).expect("token present");
        assert_eq!(&text[start..start + len], "<|VRT_7|>");
        assert_eq!(n, 7);
    }

    #[test]
    fn rejects_overflowing_index() {
        assert_eq!(find_vrt("<|VRT_99999999999|>"), None);
    }
}
