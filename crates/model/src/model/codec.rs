//! The codec of a FocusDrive model: image + prompt + completion ↔ token ids, targets and cells.
//!
//! What it is: the checkpoint's tokenizer and image processor together with the reference ids
//! (`<|VRT_k|>` = id `V + k`, `V` the embedding rows) and the merged patch grid of each image
//! ([`PatchGrid`], the one cell mapping of the workspace). Every task encodes its examples
//! through it: the chat template for one user turn `[image, text]` (the paper's prompts begin
//! with `<image>`, which the template places first), completions with their references and the
//! closing `<|im_end|>`, and the supervised targets of PaDT's completion loss (every completion
//! token, eos included; prompt tokens masked — App. A.3.2).
//! What it is not: the network ([`crate::padt::FocusModel`]) or a task's choice of texts.

use crate::error::{ModelError, Result};
use crate::padt::{LmTargets, ReferenceTokenizer};
use crate::qwen3vl::{ChatTokenizer, GridThw, ImageProcessor};
use candle_core::{Device, Tensor};
use focusdrive_format::prompt::IMAGE_PLACEHOLDER;
use focusdrive_format::PatchGrid;
use std::path::PathBuf;

/// One processed image: the model's pixel rows and both grids.
#[derive(Debug, Clone)]
pub struct ImageInput {
    /// The processor's pixel rows `(N_p, C·T·P·P)`.
    pub pixel_values: Tensor,
    /// The patch grid (not merged).
    pub grid: GridThw,
    /// The merged cells over the given image (`<|VRT_k|>` ↔ cell k, row-major).
    pub cells: PatchGrid,
}

impl ImageInput {
    /// Merged cells `(rows, cols)`.
    pub fn shape(&self) -> (usize, usize) {
        (self.cells.rows as usize, self.cells.cols as usize)
    }

    /// Number of merged cells (image tokens, reference ids).
    pub fn num_cells(&self) -> usize {
        self.cells.num_cells() as usize
    }
}

/// One example ready for a teacher-forced forward.
#[derive(Debug, Clone)]
pub struct Encoded {
    /// Prompt then completion ids (references as `V + k`).
    pub ids: Vec<u32>,
    /// Number of prompt ids.
    pub prompt_len: usize,
    /// The image.
    pub image: ImageInput,
    /// Supervised completion tokens (every completion token, `<|im_end|>` included).
    pub targets: LmTargets,
}

impl Encoded {
    /// The completion ids (after the prompt).
    pub fn completion(&self) -> &[u32] {
        &self.ids[self.prompt_len..]
    }
}

/// The user text after the image: a paper prompt without its leading `<image>`.
pub fn user_text(prompt: &str) -> &str {
    prompt.strip_prefix(IMAGE_PLACEHOLDER).unwrap_or(prompt)
}

/// Tokenizer + processor + reference ids of one model.
#[derive(Debug, Clone)]
pub struct Codec {
    /// The checkpoint's tokenizer and chat template.
    pub tokenizer: ChatTokenizer,
    /// The checkpoint's image processor.
    pub processor: ImageProcessor,
    vrt_base: u32,
    merge: usize,
    eos: u32,
}

impl Codec {
    /// A codec for a model whose references start at `vrt_base` (its embedding rows) and whose
    /// merger joins `merge × merge` patches; `dir` names the model in errors.
    pub(crate) fn new(
        tokenizer: ChatTokenizer,
        processor: ImageProcessor,
        vrt_base: u32,
        merge: usize,
        dir: PathBuf,
    ) -> Result<Self> {
        let eos = tokenizer.im_end_id.ok_or(ModelError::MissingToken {
            dir,
            token: "<|im_end|>",
            why: "it ends every assistant completion",
        })?;
        Ok(Self {
            tokenizer,
            processor,
            vrt_base,
            merge,
            eos,
        })
    }

    /// `V`: `<|VRT_k|>` is id `V + k`.
    pub fn vrt_base(&self) -> u32 {
        self.vrt_base
    }

    /// `<|im_end|>`, the end of every completion.
    pub fn eos(&self) -> u32 {
        self.eos
    }

    /// The ids that stop generation (`<|im_end|>`, `<|endoftext|>`).
    pub fn stop_ids(&self) -> Vec<u32> {
        self.tokenizer.default_stop_ids()
    }

    /// Processes an image (as it is: any frame resize is the caller's) onto `device`.
    pub fn image(&self, img: &image::RgbImage, device: &Device) -> Result<ImageInput> {
        let processed = self.processor.process(img)?;
        let grid = processed.grid;
        let (rw, rh) = processed.resized;
        let cells = PatchGrid {
            image_width: img.width(),
            image_height: img.height(),
            resized_width: rw as u32,
            resized_height: rh as u32,
            rows: (grid.h / self.merge) as u32,
            cols: (grid.w / self.merge) as u32,
        };
        let pixel_values = self.processor.pixel_values(&processed.levels, device)?;
        Ok(ImageInput {
            pixel_values,
            grid,
            cells,
        })
    }

    fn references(&self, image: &ImageInput) -> Result<ReferenceTokenizer<'_>> {
        ReferenceTokenizer::new(&self.tokenizer, self.vrt_base, image.num_cells())
    }

    /// The chat-template ids of one user turn: `image` then `prompt` (a leading `<image>` is
    /// the image's place and is dropped), then the generation prompt.
    pub fn prompt_ids(&self, prompt: &str, image: &ImageInput) -> Result<Vec<u32>> {
        self.tokenizer
            .chat_ids(user_text(prompt), image.num_cells())
    }

    /// Text with `<|VRT_k|>` references (`k` a cell of `image`) as ids, nothing added.
    pub fn text_ids(&self, text: &str, image: &ImageInput) -> Result<Vec<u32>> {
        self.references(image)?.encode(text)
    }

    /// Ids back to text, references printed as `<|VRT_k|>`, special tokens kept.
    pub fn decode(&self, ids: &[u32], image: &ImageInput) -> Result<String> {
        self.references(image)?.decode(ids)
    }

    /// Prompt + completion (+ `<|im_end|>`) with PaDT's completion targets.
    pub fn encode(&self, image: ImageInput, prompt: &str, completion: &str) -> Result<Encoded> {
        let mut ids = self.prompt_ids(prompt, &image)?;
        let prompt_len = ids.len();
        let mut tail = self.text_ids(completion, &image)?;
        tail.push(self.eos);
        let targets = LmTargets::completion(prompt_len, &tail)?;
        ids.extend(tail);
        Ok(Encoded {
            ids,
            prompt_len,
            image,
            targets,
        })
    }
}
