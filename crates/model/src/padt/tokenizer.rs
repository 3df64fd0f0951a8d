//! Text with `<|VRT_n|>` ↔ token ids (spec §6.1, PaDT `VisonTextProcessingClass`).
//!
//! What it is: PaDT adds `<|VRT_i|>` as non-special, non-normalised added tokens, so the
//! tokenizer splits text at them and encodes the pieces in between on their own; here the
//! split is `focusdrive_format::vrt::find_vrt` and `<|VRT_n|>` maps to `V + n` numerically.
//! Decoding prints ids ≥ V as `<|VRT_k|>` and the filler ids between the tokenizer size and V
//! as PaDT's `<|empty_token_i|>` (i counted from the tokenizer size).
//! What it is not: the chat template (`qwen3vl::chat`).

use crate::error::{ModelError, Result};
use crate::qwen3vl::ChatTokenizer;
use focusdrive_format::vrt::{find_vrt, vrt_token};

/// A checkpoint tokenizer plus the reference ids of one image of `n_cells` merged cells.
#[derive(Debug, Clone, Copy)]
pub struct ReferenceTokenizer<'a> {
    tok: &'a ChatTokenizer,
    vrt_base: u32,
    n_cells: usize,
}

impl<'a> ReferenceTokenizer<'a> {
    /// Wraps `tok` for references `V + k`, `k < n_cells`, with `vrt_base` = V.
    pub fn new(tok: &'a ChatTokenizer, vrt_base: u32, n_cells: usize) -> Result<Self> {
        let size = tok.vocab_size();
        if size > vrt_base as usize {
            return Err(ModelError::VocabOverlapsReferences {
                vocab: size,
                vrt_base,
            });
        }
        Ok(Self {
            tok,
            vrt_base,
            n_cells,
        })
    }

    fn reference(&self, n: u32) -> Result<u32> {
        if n as usize >= self.n_cells {
            return Err(ModelError::ReferenceTextOutsideImage {
                cell: n,
                cells: self.n_cells,
            });
        }
        self.vrt_base
            .checked_add(n)
            .ok_or(ModelError::ReferenceOverflow {
                base: self.vrt_base,
                offset: n as usize,
            })
    }

    /// Encodes `text` without special-token additions; each well-formed `<|VRT_n|>` becomes
    /// id `V + n` (an error when `n ≥ N`), malformed ones stay text.
    pub fn encode(&self, text: &str) -> Result<Vec<u32>> {
        let mut ids = Vec::new();
        let mut rest = text;
        while let Some((start, len, n)) = find_vrt(rest) {
            if start > 0 {
                ids.extend(self.tok.encode_plain(&rest[..start])?);
            }
            ids.push(self.reference(n)?);
            rest = &rest[start + len..];
        }
        if !rest.is_empty() {
            ids.extend(self.tok.encode_plain(rest)?);
        }
        Ok(ids)
    }

    /// Decodes ids (special tokens kept): text runs through the tokenizer, `V + k` as
    /// `<|VRT_k|>` (an error when `k ≥ N`), fillers as `<|empty_token_i|>`.
    pub fn decode(&self, ids: &[u32]) -> Result<String> {
        let size = self.tok.vocab_size() as u32;
        let mut out = String::new();
        let mut run: Vec<u32> = Vec::new();
        for &id in ids {
            if id < size {
                run.push(id);
                continue;
            }
            if !run.is_empty() {
                out.push_str(&self.tok.decode(&run)?);
                run.clear();
            }
            if id < self.vrt_base {
                out.push_str(&format!("<|empty_token_{}|>", id - size));
            } else {
                let k = id - self.vrt_base;
                self.reference(k)?;
                out.push_str(&vrt_token(k));
            }
        }
        if !run.is_empty() {
            out.push_str(&self.tok.decode(&run)?);
        }
        Ok(out)
    }
}
