//! Tokenizer and chat rendering for one user turn with one image (spec §5).
//!
//! What it is: `tokenizer.json` through the `tokenizers` crate (pure-Rust regex back end), the
//! Qwen3-VL Instruct template for `[image, text]` user content with the generation prompt and
//! no system turn, and the expansion of `<|image_pad|>` to the image's merged-token count
//! (as `Qwen3VLProcessor.replace_image_token` does before tokenising).
//! [`CHAT_TEMPLATE`] is the same format as the Jinja text transformers reads (an export writes it
//! as `chat_template.jinja` when the source directory has none).
//! What it is not: a Jinja engine — multi-turn, system and tool messages are not rendered here.

use super::config::Config;
use crate::error::{ModelError, Result};
use std::path::Path;
use tokenizers::Tokenizer;

/// `<|image_pad|>`, the placeholder the processor expands.
pub(crate) const IMAGE_PAD: &str = "<|image_pad|>";

/// The Qwen3-VL Instruct chat template (Jinja, as in `chat_template.jinja` of a transformers
/// checkpoint) without the tool-calling branches: system, user (text, images, videos) and
/// assistant turns and the generation prompt; [`render_user_image_turn`] is its output for one
/// `[image, text]` user turn.
pub(crate) const CHAT_TEMPLATE: &str = r#"{%- if messages[0].role == 'system' %}
    {{- '<|im_start|>system\n' }}
    {%- if messages[0].content is string %}
        {{- messages[0].content }}
    {%- else %}
        {%- for content in messages[0].content %}
            {%- if 'text' in content %}
                {{- content.text }}
            {%- endif %}
        {%- endfor %}
    {%- endif %}
    {{- '<|im_end|>\n' }}
{%- endif %}
{%- set image_count = namespace(value=0) %}
{%- set video_count = namespace(value=0) %}
{%- for message in messages %}
    {%- if message.role == "user" %}
        {{- '<|im_start|>' + message.role + '\n' }}
        {%- if message.content is string %}
            {{- message.content }}
        {%- else %}
            {%- for content in message.content %}
                {%- if content.type == 'image' or 'image' in content or 'image_url' in content %}
                    {%- set image_count.value = image_count.value + 1 %}
                    {%- if add_vision_id %}Picture {{ image_count.value }}: {% endif -%}
                    <|vision_start|><|image_pad|><|vision_end|>
                {%- elif content.type == 'video' or 'video' in content %}
                    {%- set video_count.value = video_count.value + 1 %}
                    {%- if add_vision_id %}Video {{ video_count.value }}: {% endif -%}
                    <|vision_start|><|video_pad|><|vision_end|>
                {%- elif 'text' in content %}
                    {{- content.text }}
                {%- endif %}
            {%- endfor %}
        {%- endif %}
        {{- '<|im_end|>\n' }}
    {%- elif message.role == "assistant" %}
        {{- '<|im_start|>' + message.role + '\n' }}
        {%- if message.content is string %}
            {{- message.content }}
        {%- else %}
            {%- for content_item in message.content %}
                {%- if 'text' in content_item %}
                    {{- content_item.text }}
                {%- endif %}
            {%- endfor %}
        {%- endif %}
        {{- '<|im_end|>\n' }}
    {%- endif %}
{%- endfor %}
{%- if add_generation_prompt %}
    {{- '<|im_start|>assistant\n' }}
{%- endif %}
"#;

/// The template text for one user turn `[image, text]` and the generation prompt.
pub fn render_user_image_turn(prompt: &str) -> String {
    format!(
        "<|im_start|>user\n<|vision_start|>{IMAGE_PAD}<|vision_end|>{prompt}<|im_end|>\n<|im_start|>assistant\n"
    )
}

/// The tokenizer of a checkpoint plus the ids the model needs.
#[derive(Clone)]
pub struct ChatTokenizer {
    tok: Tokenizer,
    /// `<|image_pad|>` id (from config.json).
    pub image_token_id: u32,
    /// `<|im_end|>` id when the tokenizer has it.
    pub im_end_id: Option<u32>,
    /// `<|endoftext|>` id when the tokenizer has it.
    pub endoftext_id: Option<u32>,
}

impl std::fmt::Debug for ChatTokenizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ChatTokenizer")
            .field("vocab", &self.tok.get_vocab_size(true))
            .field("image_token_id", &self.image_token_id)
            .finish()
    }
}

impl ChatTokenizer {
    /// Loads `tokenizer.json` and checks that its `<|image_pad|>` is the config's image token.
    pub fn from_dir(dir: &Path, cfg: &Config) -> Result<Self> {
        let path = dir.join("tokenizer.json");
        if !path.exists() {
            return Err(ModelError::Missing {
                dir: dir.to_path_buf(),
                what: "tokenizer.json".into(),
            });
        }
        let tok = Tokenizer::from_file(&path).map_err(|e| ModelError::Tokenizer {
            context: path.display().to_string(),
            message: e.to_string(),
        })?;
        match tok.token_to_id(IMAGE_PAD) {
            Some(id) if id == cfg.image_token_id => {}
            other => {
                return Err(ModelError::Tokenizer {
                    context: path.display().to_string(),
                    message: format!(
                        "`{IMAGE_PAD}` has id {other:?}, but config.json image_token_id is {}",
                        cfg.image_token_id
                    ),
                })
            }
        }
        Ok(Self {
            image_token_id: cfg.image_token_id,
            im_end_id: tok.token_to_id("<|im_end|>"),
            endoftext_id: tok.token_to_id("<|endoftext|>"),
            tok,
        })
    }

    /// Tokenises text as the HF tokenizer does by default (`add_special_tokens = true`).
    pub fn encode(&self, text: &str) -> Result<Vec<u32>> {
        self.encode_with(text, true)
    }

    /// Tokenises text without special-token additions (`add_special_tokens = false`).
    pub fn encode_plain(&self, text: &str) -> Result<Vec<u32>> {
        self.encode_with(text, false)
    }

    fn encode_with(&self, text: &str, add_special_tokens: bool) -> Result<Vec<u32>> {
        let enc = self
            .tok
            .encode(text, add_special_tokens)
            .map_err(|e| ModelError::Tokenizer {
                context: "encode".into(),
                message: e.to_string(),
            })?;
        Ok(enc.get_ids().to_vec())
    }

    /// Number of tokenizer entries, added tokens included (`len(tokenizer)`).
    pub fn vocab_size(&self) -> usize {
        self.tok.get_vocab_size(true)
    }

    /// The prompt ids for one image of `n_image_tokens` merged tokens followed by `prompt`.
    pub fn chat_ids(&self, prompt: &str, n_image_tokens: usize) -> Result<Vec<u32>> {
        let text = render_user_image_turn(prompt).replacen(
            IMAGE_PAD,
            &IMAGE_PAD.repeat(n_image_tokens),
            1,
        );
        self.encode(&text)
    }

    /// Decodes ids, keeping special tokens (so `<|im_end|>` is visible).
    pub fn decode(&self, ids: &[u32]) -> Result<String> {
        self.tok
            .decode(ids, false)
            .map_err(|e| ModelError::Tokenizer {
                context: "decode".into(),
                message: e.to_string(),
            })
    }

    /// Default stop ids: `<|im_end|>` and `<|endoftext|>` when present.
    pub fn default_stop_ids(&self) -> Vec<u32> {
        self.im_end_id
            .into_iter()
            .chain(self.endoftext_id)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The committed tiny checkpoint's template was written by transformers
    /// (`tools/golden/qwen3vl.py`).
    #[test]
    fn chat_template_is_the_one_transformers_wrote() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures/qwen3vl-tiny/model/chat_template.jinja");
        let written = std::fs::read_to_string(path).expect("fixture");
        assert_eq!(CHAT_TEMPLATE, written);
        assert!(CHAT_TEMPLATE.contains("<|vision_start|><|image_pad|><|vision_end|>"));
    }
}
