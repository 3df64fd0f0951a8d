//! The error type of the model crate: loading, running, describing and exporting a model.
//!
//! What it is: one enum, [`ModelError`], for every module of the crate (Qwen3-VL, PaDT
//! references, the gaze adapter, the FocusDrive model directory, device names). Each variant
//! carries what was seen — the file, the field or tensor, the expected and found shapes or
//! values, the token id and its position — so a caller branches on the variant, never on the
//! message. What it is not: a place for panics; every bad input (a config field, a missing
//! weight, an image too small, inconsistent forward inputs) surfaces as one of these.

use crate::qwen3vl::GridThw;
use focusdrive_format::Variant;
use std::path::{Path, PathBuf};

/// Everything that can go wrong in the model crate.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    // ---- Files, configs and checkpoints ------------------------------------------------------
    /// Reading or writing a file or directory failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A JSON file did not parse or a field has the wrong type.
    #[error("{}: line {line}, column {column}: {message}", path.display())]
    Json {
        /// The JSON file.
        path: PathBuf,
        /// 1-based line of the error.
        line: usize,
        /// 1-based column of the error.
        column: usize,
        /// What serde said.
        message: String,
    },
    /// A value could not be serialised to JSON.
    #[error("serialising {name}: {source}")]
    Serialize {
        /// What was serialised (a file name).
        name: &'static str,
        /// serde's error.
        #[source]
        source: serde_json::Error,
    },
    /// A file the checkpoint directory needs is absent.
    #[error("{}: missing {what}", dir.display())]
    Missing {
        /// The checkpoint directory.
        dir: PathBuf,
        /// What is missing and what would work.
        what: String,
    },
    /// A directory that must not exist yet (the tiny model is written to a new one).
    #[error("{}: already exists; the tiny model is written to a new directory", path.display())]
    AlreadyExists {
        /// The directory.
        path: PathBuf,
    },
    /// A safetensors file could not be read.
    #[error("{}: cannot read the weights: {message}", path.display())]
    Weights {
        /// The safetensors file.
        path: PathBuf,
        /// What the reader said.
        message: String,
    },
    /// A safetensors file could not be read or written (a model directory's weights).
    #[error("{}: {source}", path.display())]
    Tensors {
        /// The safetensors file (or the directory of a sharded set).
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: candle_core::Error,
    },
    /// A weight holds a NaN or an infinity (a diverged or damaged checkpoint).
    #[error(
        "{}: tensor `{name}` holds {value} at element {index}; a model with non-finite weights computes nothing meaningful (a diverged run or a damaged file)",
        path.display()
    )]
    NonFinite {
        /// The safetensors file.
        path: PathBuf,
        /// The tensor.
        name: String,
        /// Flat index of the first non-finite element.
        index: usize,
        /// `NaN`, `+inf` or `-inf`.
        value: &'static str,
    },
    /// A config field holds a value this port does not support.
    #[error("{}: field `{field}`: {message}", path.display())]
    Unsupported {
        /// The config file.
        path: PathBuf,
        /// The dotted field name, e.g. `text_config.rope_parameters.mrope_section`.
        field: String,
        /// The value seen and what is expected.
        message: String,
    },
    /// `focusdrive.json` does not parse, or a field holds an unusable value.
    #[error("{}: field `{field}`: {message}", path.display())]
    Description {
        /// The file.
        path: PathBuf,
        /// The JSON path of the field (`.` for the whole document).
        field: String,
        /// What was wrong and what would work.
        message: String,
    },
    /// A tensor the model needs is absent from the checkpoint.
    #[error("{}: no tensor `{name}` ({why}); the files hold {available} tensors", dir.display())]
    MissingTensor {
        /// The model directory.
        dir: PathBuf,
        /// The tensor name.
        name: String,
        /// Why it is required here.
        why: &'static str,
        /// How many tensors the files hold.
        available: usize,
    },
    /// A checkpoint tensor whose shape differs from the parameter's.
    #[error("{}: tensor `{name}` has shape {found:?}, the model needs {expected:?}", dir.display())]
    ShapeMismatch {
        /// The model directory.
        dir: PathBuf,
        /// The tensor name.
        name: String,
        /// The shape the model needs.
        expected: Vec<usize>,
        /// The shape in the file.
        found: Vec<usize>,
    },
    /// The tokenizer lacks a token the FocusDrive formats need.
    #[error("{}: the tokenizer has no `{token}` ({why})", dir.display())]
    MissingToken {
        /// The model directory.
        dir: PathBuf,
        /// The token text.
        token: &'static str,
        /// What needs it.
        why: &'static str,
    },
    /// The tokenizer failed to load or to encode/decode.
    #[error("tokenizer {context}: {message}")]
    Tokenizer {
        /// What was being done (the file, or `encode`, `decode`).
        context: String,
        /// The message of the `tokenizers` crate.
        message: String,
    },
    /// An image cannot be processed (too small, extreme aspect ratio, unreadable).
    #[error("image {context}: {message}")]
    Image {
        /// The image (a path or its size).
        context: String,
        /// What is wrong and what would work.
        message: String,
    },

    // ---- Settings ----------------------------------------------------------------------------
    /// A count over its documented bound (it sizes an allocation).
    #[error("{setting} {value} exceeds the limit of {max}")]
    TooLarge {
        /// The setting (`max_new_tokens`).
        setting: &'static str,
        /// The value seen.
        value: u64,
        /// The bound.
        max: u64,
    },
    /// A numeric setting out of its range (sampling, log-probabilities, the PaDT config).
    #[error("{setting} {value} must be {expected}")]
    Setting {
        /// The setting, with its owner (`temperature`, `padt config: ln_eps`).
        setting: &'static str,
        /// The value seen.
        value: f64,
        /// The range that works.
        expected: &'static str,
    },
    /// A gaze adapter config with an empty size.
    #[error(
        "gaze adapter config: channels = {channels}, out_size = [{}, {}]; all must be at \
         least 1 (the default is channels = 32, out_size = [256, 256])",
        out_size[0],
        out_size[1]
    )]
    GazeAdapterSize {
        /// The channel count.
        channels: usize,
        /// The output size `[H, W]`.
        out_size: [usize; 2],
    },
    /// A compute dtype Qwen3-VL does not compute in.
    #[error("compute dtype {dtype:?}: expected f32, bf16 or f16")]
    Dtype {
        /// The dtype asked for.
        dtype: candle_core::DType,
    },
    /// A compute dtype mixed-precision training does not support.
    #[error(
        "compute dtype {dtype:?} is not supported: use f32 or bf16 (f16 would need loss scaling, \
         which bf16, with f32's exponent range, does not)"
    )]
    ComputeDtype {
        /// The dtype asked for.
        dtype: candle_core::DType,
    },

    // ---- Batches and their rows --------------------------------------------------------------
    /// A forward pass over a batch without a single token.
    #[error("forward needs a batch with at least one token")]
    EmptyBatch,
    /// A sequence of an uncached forward without tokens.
    #[error("sequence {row} of the batch is empty (and there is no cache)")]
    EmptySequence {
        /// The row.
        row: usize,
    },
    /// A prompt of a batched generation without tokens.
    #[error("prompt {row} is empty")]
    EmptyPrompt {
        /// The row.
        row: usize,
    },
    /// A batched generation asked for no rows.
    #[error("a batched generation needs at least one row")]
    NoRows,
    /// The sampler got an empty logits row.
    #[error("empty logits")]
    EmptyLogits,
    /// A decoding call that returned no row (one was asked for).
    #[error("mixed decoding returned no row")]
    NoRowDecoded,
    /// Per-sample inputs whose count differs from the batch's.
    #[error("{given} {what} for a batch of {batch}; give one per sample")]
    PerSample {
        /// What was given (`prototype sets`, `image row ranges`, `target sets`, `position sets`).
        what: &'static str,
        /// How many were given.
        given: usize,
        /// The batch size.
        batch: usize,
    },
    /// Completions whose count differs from the prompt rows'.
    #[error("{completions} completions for {rows} rows; give one per row")]
    PerRow {
        /// Completions given.
        completions: usize,
        /// Prompt rows.
        rows: usize,
    },
    /// Sampling seeds whose count differs from the rows'.
    #[error(
        "{seeds} seeds for {rows} rows: sampling needs one seed per row (row_seed derives them)"
    )]
    Seeds {
        /// Seeds given.
        seeds: usize,
        /// Rows decoded.
        rows: usize,
    },
    /// A token id outside the embedding table.
    #[error("token id {id} at ({row}, {position}) is outside the embedding table of {table} rows")]
    TokenOutsideTable {
        /// The id.
        id: u32,
        /// Its row of the batch.
        row: usize,
        /// Its position in the row.
        position: usize,
        /// Rows of the embedding table.
        table: usize,
    },
    /// Image tokens and image features that differ in number.
    #[error("image features and image tokens do not match: {tokens} tokens, {features} features")]
    ImageFeatures {
        /// Image placeholder tokens in the batch.
        tokens: usize,
        /// Rows of merged image features.
        features: usize,
    },
    /// An embedding override at a position the batch does not have.
    #[error(
        "embedding override at ({row}, {position}) is outside the batch of {} sequences of \
         lengths {lens:?}",
        lens.len()
    )]
    OverrideOutside {
        /// The override's row.
        row: usize,
        /// The override's position.
        position: usize,
        /// The lengths of the batch's rows.
        lens: Vec<usize>,
    },
    /// Override positions and override rows that differ in number.
    #[error("{positions} override positions but {rows} override rows")]
    OverrideRows {
        /// Positions given.
        positions: usize,
        /// Embedding rows given.
        rows: usize,
    },
    /// More deepstack features than decoder layers.
    #[error("{features} deepstack features for {layers} decoder layers")]
    DeepstackLayers {
        /// Deepstack feature sets given.
        features: usize,
        /// Decoder layers.
        layers: usize,
    },

    // ---- KV cache ----------------------------------------------------------------------------
    /// A cache row index beyond the cache.
    #[error("KV cache: cannot {action} row {row}, the cache has {rows} rows")]
    CacheRow {
        /// `finish` or `keep`.
        action: &'static str,
        /// The row asked for.
        row: usize,
        /// Rows of the cache.
        rows: usize,
    },
    /// `expand_rows` on a cache that is not one row, or to zero rows.
    #[error(
        "KV cache: expand_rows({rows}) needs a cache of exactly one row and rows ≥ 1, the cache \
         has {cache_rows} rows"
    )]
    CacheExpand {
        /// Rows asked for.
        rows: usize,
        /// Rows of the cache.
        cache_rows: usize,
    },
    /// A cache of another decoder's depth.
    #[error("KV cache of {cache} layers used with a decoder of {decoder}")]
    CacheLayers {
        /// Layers of the cache.
        cache: usize,
        /// Layers of the decoder.
        decoder: usize,
    },
    /// A batch whose size differs from the cache's rows.
    #[error("a batch of {batch} sequences given to a KV cache of {rows} rows")]
    CacheBatch {
        /// Sequences of the batch.
        batch: usize,
        /// Rows of the cache.
        rows: usize,
    },
    /// New tokens for a row that is finished.
    #[error("row {row} is finished but was given {tokens} new tokens")]
    FinishedRow {
        /// The row.
        row: usize,
        /// New tokens given.
        tokens: usize,
    },
    /// A row with neither new nor cached tokens.
    #[error("row {row} has no tokens: neither new ones nor cached ones")]
    NoTokens {
        /// The row.
        row: usize,
    },
    /// A graph-keeping cache asked to append to rows of different lengths.
    #[error(
        "a graph-keeping KV cache appends only to rows of equal length, not {lens:?}; decode \
         with an in-place cache"
    )]
    UnevenGraphCache {
        /// The cached lengths of the rows.
        lens: Vec<usize>,
    },

    // ---- Attention, positions and images -----------------------------------------------------
    /// Attention inputs whose shapes do not fit together.
    #[error("attention: {problem} (q {q:?}, k {k:?}, v {v:?})")]
    AttentionShapes {
        /// What does not fit.
        problem: String,
        /// The query shape.
        q: Vec<usize>,
        /// The key shape.
        k: Vec<usize>,
        /// The value shape.
        v: Vec<usize>,
    },
    /// Query rows that are not a whole number of mask blocks.
    #[error(
        "attention: {rows} query rows per head group are not a multiple of the mask's \
         {positions} positions"
    )]
    MaskRows {
        /// Query rows per head group.
        rows: usize,
        /// Positions of the mask.
        positions: usize,
    },
    /// Positions of a row that count neither its new tokens nor its cached + new ones.
    #[error(
        "sequence {row}: {given} positions given, expected {new} (its new tokens) or {total} \
         (cached + new)"
    )]
    PositionCount {
        /// The row.
        row: usize,
        /// Positions given.
        given: usize,
        /// Its new tokens.
        new: usize,
        /// Its cached + new tokens.
        total: usize,
    },
    /// A row with more positions than the batch is wide.
    #[error("sequence {row} has {positions} positions, more than the batch width {width}")]
    PositionsWiderThanBatch {
        /// The row.
        row: usize,
        /// Its positions.
        positions: usize,
        /// The batch width.
        width: usize,
    },
    /// A run of image tokens with no image grid left for it.
    #[error("image token run at position {start} has no image grid left ({grids} grids given)")]
    ImageRunWithoutGrid {
        /// Where the run starts.
        start: usize,
        /// Grids given.
        grids: usize,
    },
    /// A run of image tokens whose length differs from its grid's merged tokens.
    #[error(
        "image token run at position {start} has {run} tokens but its grid {}×{}×{} needs {needs}",
        grid.t, grid.h, grid.w
    )]
    ImageRunLength {
        /// Where the run starts.
        start: usize,
        /// Tokens of the run.
        run: usize,
        /// The grid.
        grid: GridThw,
        /// Merged tokens the grid needs.
        needs: usize,
    },
    /// More image grids than runs of image tokens.
    #[error("{grids} image grids given but the tokens hold fewer image runs")]
    ExtraImageGrids {
        /// Grids given.
        grids: usize,
    },
    /// Pixel levels that are not whole patch rows.
    #[error("pixel levels: {values} values is not a multiple of the row length {row_len}")]
    PixelLevels {
        /// Levels given.
        values: usize,
        /// Values of one patch row.
        row_len: usize,
    },
    /// `pixel_values` whose shape differs from what the grids need.
    #[error(
        "pixel_values is {}×{}, but the grids {grids:?} need {}×{}",
        found[0], found[1], expected[0], expected[1]
    )]
    PixelValuesShape {
        /// The shape seen `[rows, columns]`.
        found: [usize; 2],
        /// The shape the grids need.
        expected: [usize; 2],
        /// The grids.
        grids: Vec<GridThw>,
    },
    /// A grid that the merge size does not divide.
    #[error("grid {grid:?} is not divisible by the merge size {merge}")]
    GridNotMergeable {
        /// The grid.
        grid: GridThw,
        /// The spatial merge size.
        merge: usize,
    },

    // ---- PaDT visual references --------------------------------------------------------------
    /// A reference operation on a variant without visual references.
    #[error("the {variant} variant has no visual references (use focusdrive or learned-id)")]
    NoReferences {
        /// The variant.
        variant: Variant,
    },
    /// Prototype sets given to a variant without references.
    #[error("{sets} prototype sets given to the {variant} variant, which has no references")]
    PrototypesWithoutReferences {
        /// Sets given.
        sets: usize,
        /// The variant.
        variant: Variant,
    },
    /// A tokenizer whose ids reach into the reference ids.
    #[error(
        "the tokenizer has {vocab} entries, more than the {vrt_base} embedding rows that start \
         the reference ids"
    )]
    VocabOverlapsReferences {
        /// Tokenizer entries.
        vocab: usize,
        /// The first reference id.
        vrt_base: u32,
    },
    /// `<|VRT_n|>` in a text for an image of fewer cells.
    #[error(
        "<|VRT_{cell}|> names cell {cell}, but the image has {cells} cells (n must be < {cells})"
    )]
    ReferenceTextOutsideImage {
        /// n.
        cell: u32,
        /// Cells of the image.
        cells: usize,
    },
    /// A reference id that does not fit in a u32.
    #[error("reference id {base} with offset {offset} overflows a u32 token id")]
    ReferenceOverflow {
        /// The id (or the first reference id).
        base: u32,
        /// What is added to it (a cell, an image's column offset).
        offset: usize,
    },
    /// Image row ranges outside the merged embeddings.
    #[error("image rows {rows:?} are outside the {embeds} merged embeddings")]
    ImageRows {
        /// The range.
        rows: std::ops::Range<usize>,
        /// Merged embedding rows.
        embeds: usize,
    },
    /// A reference token in the input of a variant without references.
    #[error(
        "token id {id} at ({row}, {position}) is a visual reference, but the {variant} variant \
         has none (ids must be < {vrt_base})"
    )]
    ReferenceInTextVariant {
        /// The id.
        id: u32,
        /// Its row.
        row: usize,
        /// Its position.
        position: usize,
        /// The variant.
        variant: Variant,
        /// The first reference id.
        vrt_base: u32,
    },
    /// A reference token in a row without an image or prototypes.
    #[error("reference id {id} at ({row}, {position}) but no image or prototypes were given")]
    ReferenceWithoutImage {
        /// The id.
        id: u32,
        /// Its row.
        row: usize,
        /// Its position.
        position: usize,
    },
    /// A reference token to a cell the row's image does not have.
    #[error(
        "reference <|VRT_{cell}|> (id {id}) at ({row}, {position}) but sample {row}'s image has \
         {cells} cells (k must be < {cells})"
    )]
    ReferenceOutsideImage {
        /// k.
        cell: usize,
        /// The id.
        id: u32,
        /// Its row.
        row: usize,
        /// Its position.
        position: usize,
        /// Cells of the row's image.
        cells: usize,
    },
    /// A reference beyond the learned-id table.
    #[error(
        "reference <|VRT_{cell}|> at ({row}, {position}) is beyond the learned-id table of \
         {table} rows"
    )]
    ReferenceOutsideIdTable {
        /// k.
        cell: usize,
        /// Its row.
        row: usize,
        /// Its position.
        position: usize,
        /// Rows of the learned-id table.
        table: usize,
    },

    // ---- Losses and log-probabilities --------------------------------------------------------
    /// A completion target without a prompt to predict it from.
    #[error("a completion needs a prompt of at least one token to predict from")]
    CompletionWithoutPrompt,
    /// A completion token outside text + the row's references.
    #[error(
        "completion {completion}, token {token}: id {id} is outside text ({text}) + the image's \
         {references} references"
    )]
    CompletionToken {
        /// The completion (row).
        completion: usize,
        /// The token's index in it.
        token: usize,
        /// The id.
        id: u32,
        /// Text ids (the first reference id).
        text: usize,
        /// References of the row's image.
        references: usize,
    },
    /// A loss target at a position beyond its sequence.
    #[error("sample {sample}: target position {position} is outside the sequence of {len}")]
    TargetPosition {
        /// The sample.
        sample: usize,
        /// The target's position.
        position: usize,
        /// The sequence length.
        len: usize,
    },
    /// A loss target id outside text + the sample's references.
    #[error(
        "sample {sample}: target id {id} at position {position} is outside text ({text}) + \
         {references} references"
    )]
    TargetId {
        /// The sample.
        sample: usize,
        /// The id.
        id: u32,
        /// Its position.
        position: usize,
        /// Text ids (the first reference id).
        text: u32,
        /// References of the sample's image.
        references: usize,
    },
    /// Object patches on a text target.
    #[error(
        "sample {sample}: object patches given for the text target {id} at position {position}; \
         the robust CE applies to reference targets only"
    )]
    PatchesOnText {
        /// The sample.
        sample: usize,
        /// The text id.
        id: u32,
        /// Its position.
        position: usize,
    },
    /// An object patch the sample's image does not have.
    #[error("sample {sample}: object patch {patch} at position {position} but the image has {cells} cells")]
    PatchOutsideImage {
        /// The sample.
        sample: usize,
        /// The patch (cell).
        patch: u32,
        /// The target's position.
        position: usize,
        /// Cells of the image.
        cells: usize,
    },

    // ---- Gaze ----------------------------------------------------------------------------------
    /// A tensor of a shape the operation does not take.
    #[error("{what} has shape {shape:?}; expected {expected}")]
    TensorShape {
        /// The operation and tensor (`gaze adapter: z`).
        what: &'static str,
        /// The shape seen.
        shape: Vec<usize>,
        /// What would work.
        expected: &'static str,
    },
    /// Reference scores that do not fill the gaze grid.
    #[error(
        "gaze adapter: z has N = {scores} scores but the grid is Hp × Wp = {} × {} = {}; they \
         must be equal (18 × 32 = 576 at 1024×576)",
        grid.0, grid.1, grid.0 * grid.1
    )]
    GazeGrid {
        /// N.
        scores: usize,
        /// `(Hp, Wp)`.
        grid: (usize, usize),
    },
    /// Gaze logits and target of different shapes, or not `(B, H, W)`.
    #[error(
        "gaze loss: logits have shape {logits:?} and the target {target:?}; both must be the \
         same (B, H, W)"
    )]
    GazeLossShapes {
        /// The logits' shape.
        logits: Vec<usize>,
        /// The target's shape.
        target: Vec<usize>,
    },
    /// A gaze target outside [0, 1].
    #[error(
        "gaze loss: target values span [{lo}, {hi}]; expected a map in [0, 1] (an 8-bit gaze map \
         divided by 255)"
    )]
    GazeTargetRange {
        /// The smallest value.
        lo: f32,
        /// The largest value.
        hi: f32,
    },
    /// The model has no gaze adapter, but a gaze readout was asked for.
    #[error("the model has no gaze adapter (its focusdrive.json has no `gaze_adapter`); train one with `gaze train`")]
    NoGazeAdapter,

    // ---- Building and training ---------------------------------------------------------------
    /// A layer built without the bias it needs.
    #[error("{layer} built without bias")]
    NoBias {
        /// The layer.
        layer: &'static str,
    },
    /// A lock poisoned by a panic on another thread.
    #[error("the {what} is poisoned by an earlier panic")]
    Poisoned {
        /// What holds the lock.
        what: &'static str,
    },
    /// A Kaiming initialiser passed where an explicit bound is needed.
    #[error("initialiser of `{name}`: give Kaiming as an explicit Uniform/Randn bound")]
    KaimingInit {
        /// The variable.
        name: String,
    },
    /// An operation that needs trainable parameters was called on a frozen model.
    #[error("the model was loaded frozen (no gradients); {what} needs a trainable load")]
    Frozen {
        /// What was attempted.
        what: &'static str,
    },

    // ---- Devices -----------------------------------------------------------------------------
    /// A device name that is neither `cpu` nor `cuda:N`.
    #[error("expected `cpu` or `cuda:N`, got `{text}`")]
    DeviceName {
        /// The name given.
        text: String,
    },
    /// `cuda:N` named a device this build or machine cannot open.
    #[error("CUDA device {ordinal} is not available: {source}")]
    DeviceUnavailable {
        /// N.
        ordinal: usize,
        /// candle's error (no CUDA support in this build, no driver, no such device).
        #[source]
        source: candle_core::Error,
    },

    /// A tensor operation failed (a shape mismatch inside the model, a missing tensor).
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

/// The result type of the crate.
pub type Result<T> = std::result::Result<T, ModelError>;

impl ModelError {
    /// Wraps a serde_json error with the file it came from.
    pub(crate) fn json(path: &Path, err: serde_json::Error) -> Self {
        Self::Json {
            path: path.to_path_buf(),
            line: err.line(),
            column: err.column(),
            message: err.to_string(),
        }
    }

    /// Wraps an I/O error with the file it came from.
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
