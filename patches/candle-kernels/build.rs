// candle-kernels 0.11.1's build script, patched for FocusDrive (see PATCH.md): the PTX kernels are
// built exactly as upstream builds them; the statically compiled GGUF / MoE kernels (`libmoe.a`,
// fifteen nvcc compilations to machine code that take about half an hour on two cores) are
// replaced by stubs that abort with a message, since FocusDrive runs no quantized or
// mixture-of-experts model.
use cudaforge::{KernelBuilder, Result};
use std::env;
use std::path::PathBuf;

fn main() -> Result<()> {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-changed=src");
    println!("cargo::rerun-if-changed=src/compatibility.cuh");
    println!("cargo::rerun-if-changed=src/cuda_utils.cuh");
    println!("cargo::rerun-if-changed=src/binary_op_macros.cuh");

    // Build for PTX
    let out_dir = PathBuf::from(env::var("OUT_DIR").unwrap());
    let ptx_path = out_dir.join("ptx.rs");
    let bindings = KernelBuilder::new()
        .source_dir("src") // Scan src/ for .cu files
        .exclude(&["moe_*.cu", "mmvq_gguf.cu", "mmq_*.cu"]) // Exclude statically compiled kernels from ptx build
        .arg("--expt-relaxed-constexpr")
        .arg("-std=c++17")
        .arg("-O3")
        .build_ptx()?;

    bindings.write(&ptx_path)?;

    // FocusDrive: every function `src/ffi.rs` declares, as a stub that aborts.
    let ffi = std::fs::read_to_string("src/ffi.rs").expect("src/ffi.rs");
    let mut stubs = String::from("#include <stdio.h>\n#include <stdlib.h>\n");
    for name in ffi.split("pub fn ").skip(1).filter_map(|rest| rest.split('(').next()) {
        stubs.push_str(&format!(
            "void {name}(void) {{ fputs(\"candle-kernels: {name} is not built in FocusDrive \
             (GGUF / MoE kernels, see patches/candle-kernels/PATCH.md)\\n\", stderr); abort(); }}\n"
        ));
    }
    let stub_file = out_dir.join("moe_stubs.c");
    std::fs::write(&stub_file, stubs).expect("writing the stubs");
    cc::Build::new().file(&stub_file).compile("moe");
    Ok(())
}
