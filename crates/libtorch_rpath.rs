//! Build script shared by every package that links tch (mamic-core, mamic-cli, the facade).
//! torch-sys links libtorch but puts its rpath only on its own C++ object, so our test
//! executables would fail with "libtorch_cpu.so: cannot open shared object file".
//! torch-sys exports the library directory as DEP_TCH_LIBTORCH_LIB; we embed it.
fn main() {
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
