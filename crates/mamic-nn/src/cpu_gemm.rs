//! Float32 matrix products on the CPU by the `gemm` crate, for the CPUs where it beats
//! libtorch's BLAS (MKL) at the networks' sizes.
//!
//! Why: on this project's AMD EPYC (Zen 2, AVX2 + FMA, no AVX-512) MKL's sgemm reaches
//! 76 GFLOP/s on one thread for a 256 x 256 x 256 product, 71 % of the core's measured
//! FMA peak (107 GFLOP/s), while the `gemm` crate's AVX2 kernels reach 93-98 GFLOP/s on
//! the three shapes of a layer's passes. The DDPG update is almost all such products, so
//! it runs at the speed of whichever library computes them. On CPUs with AVX-512 MKL uses
//! it and the `gemm` crate (on stable Rust) does not, so there libtorch stays the choice
//! (`ddpg.cpu_matmul`, resolved by [`use_gemm_crate`]).
//!
//! Every product here runs on one thread (`Parallelism::None`): the update's two halves
//! already run on a thread each, and one thread per product keeps results independent of
//! how many threads exist.
use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor};

/// Which library computes the float32 products on the CPU (mamic-core's
/// `ddpg.cpu_matmul`): libtorch's BLAS, the `gemm` crate, or whichever
/// [`gemm_crate_is_faster_here`] says (resolved by [`use_gemm_crate`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CpuMatmul {
    Auto,
    Libtorch,
    Gemm,
}

/// Whether this CPU runs the `gemm` crate's fast kernels (x86-64 with AVX2 and FMA).
pub fn gemm_crate_runs_here() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("fma") && std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether the `gemm` crate is the faster library here: its kernels run and the CPU lacks
/// AVX-512 (which MKL uses and the crate, on stable Rust, does not).
pub fn gemm_crate_is_faster_here() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        gemm_crate_runs_here() && !std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether the networks' float32 products use the `gemm` crate: never off the CPU; for
/// `auto`, only where it is the faster library and each product gets one thread.
pub fn use_gemm_crate(choice: CpuMatmul, device: Device, threads_per_product: usize) -> bool {
    if device != Device::Cpu {
        return false;
    }
    match choice {
        CpuMatmul::Libtorch => false,
        CpuMatmul::Gemm => true,
        CpuMatmul::Auto => threads_per_product <= 1 && gemm_crate_is_faster_here(),
    }
}

/// A 2-D float32 CPU tensor's sizes and strides (in elements), checked.
fn layout(t: &Tensor, what: &str) -> ([usize; 2], [isize; 2]) {
    assert_eq!(t.kind(), Kind::Float, "{what}: float32 expected");
    assert_eq!(t.device(), Device::Cpu, "{what}: a CPU tensor expected");
    let (size, stride) = (t.size(), t.stride());
    assert_eq!(
        size.len(),
        2,
        "{what}: a matrix expected, got sizes {size:?}"
    );
    (
        [size[0] as usize, size[1] as usize],
        [stride[0] as isize, stride[1] as isize],
    )
}

/// The byte range a matrix's elements lie in (non-negative strides, as libtorch's).
fn span(t: &Tensor, size: [usize; 2], stride: [isize; 2]) -> (usize, usize) {
    let start = t.data_ptr() as usize;
    let last: usize = (0..2)
        .map(|d| size[d].saturating_sub(1) * stride[d].unsigned_abs())
        .sum();
    (start, start + (last + 1) * std::mem::size_of::<f32>())
}

/// out = a b, or out += a b with `accumulate`. `a` [m, k], `b` [k, n] and `out` [m, n] are
/// float32 CPU matrices of any strides (transposed views included); `out` must not
/// overlap `a` or `b`, and must not be a broadcast view (every element its own memory).
pub fn matmul_into(out: &mut Tensor, a: &Tensor, b: &Tensor, accumulate: bool) {
    let ([m, k], [a_rs, a_cs]) = layout(a, "left factor");
    let ([k2, n], [b_rs, b_cs]) = layout(b, "right factor");
    let ([m2, n2], [o_rs, o_cs]) = layout(out, "product");
    assert!(
        k == k2 && m == m2 && n == n2,
        "product shapes: [{m}, {k}] x [{k2}, {n}] into [{m2}, {n2}]"
    );
    if m == 0 || n == 0 {
        return; // no element to write (and empty tensors' pointers may be null)
    }
    assert!(
        (o_rs != 0 || m == 1) && (o_cs != 0 || n == 1),
        "the product must not be a broadcast view"
    );
    let product = span(out, [m, n], [o_rs, o_cs]);
    for (factor, size, stride) in [(a, [m, k], [a_rs, a_cs]), (b, [k, n], [b_rs, b_cs])] {
        let f = span(factor, size, stride);
        assert!(
            product.1 <= f.0 || f.1 <= product.0,
            "the product must not overlap a factor"
        );
    }
    // SAFETY: the pointers and strides describe the three tensors' elements, all in
    // bounds (libtorch's sizes and strides); `out` overlaps neither factor (checked
    // above). The caller must not let another thread touch these tensors' memory
    // meanwhile (shallow clones share it; none of the learner's do). gemm computes
    // dst = alpha dst + beta (lhs rhs), reading dst only if asked.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            out.data_ptr() as *mut f32,
            o_cs,
            o_rs,
            accumulate,
            a.data_ptr() as *const f32,
            a_cs,
            a_rs,
            b.data_ptr() as *const f32,
            b_cs,
            b_rs,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// a b as a new contiguous tensor.
pub fn matmul(a: &Tensor, b: &Tensor) -> Tensor {
    let (m, n) = (a.size()[0], b.size()[1]);
    let mut out = Tensor::empty([m, n], (Kind::Float, Device::Cpu));
    matmul_into(&mut out, a, b, false);
    out
}

/// bias + x w^T (a linear layer's forward, as `bias.addmm(x, w.tr())`), then, for a
/// hidden layer (`hidden_slope` given), its activation: ReLU for slope 0, else the leaky
/// ReLU max(v, slope v). The bias and the activation are one pass over the product (in
/// place), not libtorch's bias copy that the product then reads and its separate ReLU
/// pass: at batch 256 those cost as much as a tenth of a 256 x 256 layer's product.
pub fn linear(x: &Tensor, w: &Tensor, bias: &Tensor, hidden_slope: Option<f32>) -> Tensor {
    let (rows, outputs) = (x.size()[0], w.size()[0]);
    assert!(
        bias.kind() == Kind::Float
            && bias.device() == Device::Cpu
            && bias.size() == [outputs]
            && bias.is_contiguous(),
        "bias: a contiguous float32 CPU vector of {outputs} expected"
    );
    let mut out = Tensor::empty([rows, outputs], (Kind::Float, Device::Cpu));
    if out.numel() == 0 {
        return out; // (its data pointer may be null, which a slice must not be)
    }
    matmul_into(&mut out, x, &w.tr(), false);
    // SAFETY: `out` is the contiguous [rows, outputs] tensor made above, which nothing
    // else references; `bias` is a contiguous float32 vector of `outputs` (checked), only
    // read, and distinct from `out`.
    let (out_values, bias_values) = unsafe {
        (
            std::slice::from_raw_parts_mut(out.data_ptr() as *mut f32, (rows * outputs) as usize),
            std::slice::from_raw_parts(bias.data_ptr() as *const f32, outputs as usize),
        )
    };
    // As libtorch's ReLU: negatives to (positive) zero, NaN kept (so a diverging loss
    // shows); slope 0 is kept apart because 0 v would be -0 for a negative v.
    let negative = |v: f32| match hidden_slope {
        None => v,
        Some(slope) if slope == 0.0 => 0.0,
        Some(slope) => slope * v,
    };
    for row in out_values.chunks_exact_mut(outputs as usize) {
        for (value, &b) in row.iter_mut().zip(bias_values) {
            let v = *value + b;
            *value = if v < 0.0 { negative(v) } else { v };
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Tensor, b: &Tensor) -> bool {
        a.allclose(b, 1e-5, 1e-4, false)
    }

    #[test]
    fn products_equal_libtorch_for_every_layout_a_layer_uses() {
        tch::manual_seed(3);
        let x = Tensor::randn([37, 29], (Kind::Float, Device::Cpu));
        let w = Tensor::randn([11, 29], (Kind::Float, Device::Cpu));
        let bias = Tensor::randn([11], (Kind::Float, Device::Cpu));
        let g = Tensor::randn([37, 11], (Kind::Float, Device::Cpu));
        // Forward, input gradient, weight gradient.
        assert!(close(
            &linear(&x, &w, &bias, None),
            &bias.addmm(&x, &w.tr())
        ));
        assert!(close(
            &linear(&x, &w, &bias, Some(0.0)),
            &bias.addmm(&x, &w.tr()).relu()
        ));
        let pre = bias.addmm(&x, &w.tr());
        assert!(close(
            &linear(&x, &w, &bias, Some(0.2)),
            &pre.maximum(&(&pre * 0.2))
        ));
        assert!(close(&matmul(&g, &w), &g.mm(&w)));
        assert!(close(&matmul(&g.tr(), &x), &g.tr().mm(&x)));
        // Into a view of a bigger flat buffer, as a weight gradient is written.
        let flat = Tensor::zeros([5 + 11 * 29], (Kind::Float, Device::Cpu));
        let mut view = flat.narrow(0, 5, 11 * 29).view([11, 29]);
        matmul_into(&mut view, &g.tr(), &x, false);
        assert!(close(
            &flat.narrow(0, 5, 11 * 29).view([11, 29]),
            &g.tr().mm(&x)
        ));
        assert_eq!(
            f64::try_from(flat.narrow(0, 0, 5).abs().sum(Kind::Float)).unwrap(),
            0.0
        );
        // Accumulating adds to what is there.
        let mut acc = Tensor::ones([37, 29], (Kind::Float, Device::Cpu));
        matmul_into(&mut acc, &g, &w, true);
        assert!(close(&acc, &(g.mm(&w) + 1.0)));
    }

    /// Whether `product` (float32) is the exact product `bias + a b` as far as float32
    /// arithmetic allows, for a sum of k terms with u = 2^-24, the exact product and the
    /// scale S = |bias| + |a| |b| computed in float64: every element within the bound that
    /// holds for any order of summation, |error| <= k u / (1 - k u) S (Higham, Accuracy
    /// and Stability of Numerical Algorithms, 3.1), and the root-mean-square error within
    /// sqrt(k) u rms(S), the size of rounding errors that do not pile up. Two correct
    /// float32 products that sum in different orders (ours, libtorch's, each CPU's
    /// kernels) meet both; a wrong element, or an error that grows with k, does not. (A
    /// fixed tolerance between ours and libtorch's held on AVX2 and failed on Zen 5's
    /// AVX-512 kernels at 2048 rows: ours 1.9e-4 and libtorch's 6.0e-5 from the exact
    /// product, whose elements reach 200.) Returns the two errors over their bounds.
    fn rounding_errors(product: &Tensor, a: &Tensor, b: &Tensor, bias: Option<&Tensor>) -> (f64, f64) {
        let (a, b) = (a.to_kind(Kind::Double), b.to_kind(Kind::Double));
        let mut exact = a.mm(&b);
        let mut scale = a.abs().mm(&b.abs());
        let mut terms = a.size()[1];
        if let Some(bias) = bias {
            exact += bias.to_kind(Kind::Double);
            scale += bias.to_kind(Kind::Double).abs();
            terms += 1;
        }
        assert_eq!(product.size(), exact.size());
        if exact.numel() == 0 {
            return (0.0, 0.0);
        }
        let (k, u) = (terms.max(1) as f64, 2f64.powi(-24));
        let error = (product.to_kind(Kind::Double) - exact).abs();
        let worst = f64::try_from((&error / (&scale * (k * u / (1.0 - k * u)) + f64::MIN_POSITIVE)).max()).unwrap();
        let rms = |t: &Tensor| f64::try_from(t.square().mean(Kind::Double).sqrt()).unwrap();
        (worst, rms(&error) / (k.sqrt() * u * rms(&scale) + f64::MIN_POSITIVE))
    }

    #[test]
    fn products_at_the_networks_sizes_are_exact_to_float32_rounding_like_libtorchs() {
        tch::manual_seed(5);
        // (rows, inputs, outputs) of the layers: batch 256 or 2048, or a few acting envs.
        for (rows, n_in, n_out) in [
            (256, 28, 256),
            (256, 256, 256),
            (256, 256, 1),
            (256, 256, 4),
            (1, 28, 256),
            (8, 256, 256),
            (2048, 256, 256),
            (0, 28, 256),
        ] {
            let x = Tensor::randn([rows, n_in], (Kind::Float, Device::Cpu));
            let w = Tensor::randn([n_out, n_in], (Kind::Float, Device::Cpu));
            let bias = Tensor::randn([n_out], (Kind::Float, Device::Cpu));
            let g = Tensor::randn([rows, n_out], (Kind::Float, Device::Cpu));
            let shape = format!("rows {rows}, {n_in} -> {n_out}");
            for (what, ours, theirs, a, b, bias) in [
                ("forward", linear(&x, &w, &bias, None), bias.addmm(&x, &w.tr()), &x, w.tr(), Some(&bias)),
                ("input gradient", matmul(&g, &w), g.mm(&w), &g, w.shallow_clone(), None),
                ("weight gradient", matmul(&g.tr(), &x), g.tr().mm(&x), &g.tr(), x.shallow_clone(), None),
            ] {
                for (who, product) in [("ours", &ours), ("libtorch", &theirs)] {
                    let (worst, rms) = rounding_errors(product, a, &b, bias);
                    assert!(worst <= 1.0 && rms <= 1.0, "{who}: {what}, {shape}: element error {worst:.2} of its bound, rms error {rms:.2} of its bound");
                }
            }
        }
    }

    #[test]
    fn the_same_product_twice_is_bit_identical() {
        tch::manual_seed(4);
        let a = Tensor::randn([256, 256], (Kind::Float, Device::Cpu));
        let b = Tensor::randn([256, 256], (Kind::Float, Device::Cpu));
        assert!(matmul(&a, &b).equal(&matmul(&a, &b)));
    }

    #[test]
    fn auto_keeps_libtorch_off_the_cpu_and_for_multithreaded_products() {
        assert!(!use_gemm_crate(CpuMatmul::Gemm, Device::Cuda(0), 1));
        assert!(!use_gemm_crate(CpuMatmul::Auto, Device::Cpu, 2));
        assert!(!use_gemm_crate(CpuMatmul::Libtorch, Device::Cpu, 1));
        assert!(use_gemm_crate(CpuMatmul::Gemm, Device::Cpu, 4));
        assert_eq!(
            use_gemm_crate(CpuMatmul::Auto, Device::Cpu, 1),
            gemm_crate_is_faster_here()
        );
    }
}
