//! Reference arithmetic for the tests of hand-written gradients (the learners' and the
//! goal GAN's): an [`Mlp`](crate::Mlp)'s function in autograd operations, and a relative
//! closeness check. Nothing that trains uses it.
use tch::Tensor;

/// The ReLU MLP of `layers` ((inputs, outputs) per layer, linear output) on the flat
/// parameters `params` laid out as [`Mlp`](crate::Mlp) lays them out (per layer the
/// weights, row-major [outputs, inputs], then the biases), built from autograd
/// operations, so that gradients flow into `params`.
pub fn autograd_mlp(params: &Tensor, layers: &[(i64, i64)], x: &Tensor) -> Tensor {
    autograd_leaky_mlp(params, layers, x, 0.0)
}

/// [`autograd_mlp`] with leaky ReLU hidden layers, max(v, `slope` v) (0: ReLU), as
/// [`Mlp::with_negative_slope`](crate::Mlp::with_negative_slope) makes them.
pub fn autograd_leaky_mlp(
    params: &Tensor,
    layers: &[(i64, i64)],
    x: &Tensor,
    slope: f64,
) -> Tensor {
    let mut h = x.shallow_clone();
    let mut offset = 0;
    for (l, &(n_in, n_out)) in layers.iter().enumerate() {
        let w = params.narrow(0, offset, n_in * n_out).view([n_out, n_in]);
        let b = params.narrow(0, offset + n_in * n_out, n_out);
        offset += n_in * n_out + n_out;
        h = h.linear(&w, Some(&b));
        if l + 1 < layers.len() {
            h = if slope == 0.0 {
                h.relu()
            } else {
                h.maximum(&(&h * slope))
            };
        }
    }
    h
}

/// Asserts max |a - b| <= tolerance * max |b| (and that b is not all zeros), naming
/// `what` and both figures otherwise.
pub fn assert_close(a: &Tensor, b: &Tensor, tolerance: f64, what: &str) {
    let scale = f64::try_from(b.abs().max()).unwrap();
    let diff = f64::try_from((a - b).abs().max()).unwrap();
    assert!(
        scale > 0.0 && diff <= tolerance * scale,
        "{what}: max difference {diff} against max {scale}"
    );
}
