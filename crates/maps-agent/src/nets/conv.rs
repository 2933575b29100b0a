//! DreamerV2's convolutional encoder and transposed-convolutional decoder for 64×64 images.

use tch::nn::{Init, Path};
use tch::Tensor;

use super::{glorot_bound, Compute, Linear};

/// A convolution (or transposed convolution) with stride 2, no padding, Glorot-uniform kernel
/// and zero bias.
#[derive(Debug)]
struct Conv {
    weight: Tensor,
    bias: Tensor,
    transposed: bool,
    compute: Compute,
}

impl Conv {
    fn new(p: &Path, cin: i64, cout: i64, k: i64, transposed: bool, compute: Compute) -> Self {
        let bound = glorot_bound(cin * k * k, cout * k * k);
        // PyTorch's layouts: conv `[out, in, k, k]`, transposed conv `[in, out, k, k]`.
        let dims = if transposed {
            [cin, cout, k, k]
        } else {
            [cout, cin, k, k]
        };
        let weight = p.var(
            "weight",
            &dims,
            Init::Uniform {
                lo: -bound,
                up: bound,
            },
        );
        let bias = p.var("bias", &[cout], Init::Const(0.0));
        Conv {
            weight,
            bias,
            transposed,
            compute,
        }
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        let c = self.compute;
        let (x, w, b) = (c.cast(x), c.cast(&self.weight), c.cast(&self.bias));
        let y = if self.transposed {
            x.conv_transpose2d(&w, Some(&b), [2, 2], [0, 0], [0, 0], 1, [1, 1])
        } else {
            x.conv2d(&w, Some(&b), [2, 2], [0, 0], [1, 1], 1)
        };
        c.back(y)
    }
}

/// "Valid" stride-2 convolutions with `depth · 2^i` channels and ELU (`convs.{i}`), flattened.
/// With depth 48 and kernels 4,4,4,4 a 64×64 image becomes 31, 14, 6, 2 pixels and the embedding
/// has 384·2·2 = 1536 values.
#[derive(Debug)]
pub struct ConvEncoder {
    convs: Vec<Conv>,
    embed: i64,
}

impl ConvEncoder {
    pub fn new(
        p: &Path,
        channels: i64,
        image: i64,
        depth: i64,
        kernels: &[usize],
        compute: Compute,
    ) -> Self {
        let cp = p / "convs";
        let (mut cin, mut size) = (channels, image);
        let mut convs = Vec::new();
        for (i, &k) in kernels.iter().enumerate() {
            let cout = depth << i;
            convs.push(Conv::new(&(&cp / i), cin, cout, k as i64, false, compute));
            cin = cout;
            size = (size - k as i64) / 2 + 1;
        }
        ConvEncoder {
            convs,
            embed: cin * size * size,
        }
    }

    /// Size of the flattened embedding.
    pub fn embed_size(&self) -> i64 {
        self.embed
    }

    /// # Shapes
    /// `x: [N, C, H, W]` (preprocessed) → `[N, embed]`.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        let mut h = x.shallow_clone();
        for conv in &self.convs {
            h = conv.forward(&h).elu();
        }
        h.flatten(1, -1)
    }
}

/// `linear` to `32·depth` values as a 1×1 image, then stride-2 transposed convolutions
/// (`deconvs.{i}`) with `2^(L−i−2)·depth` channels and ELU, the last one to the image's
/// channels without activation: kernels 5,5,6,6 give 5, 13, 30, 64 pixels.
#[derive(Debug)]
pub struct ConvDecoder {
    linear: Linear,
    deconvs: Vec<Conv>,
    first: i64,
}

impl ConvDecoder {
    pub fn new(
        p: &Path,
        inputs: i64,
        channels: i64,
        depth: i64,
        kernels: &[usize],
        compute: Compute,
    ) -> Self {
        let first = 32 * depth;
        let linear = Linear::new(&(p / "linear"), inputs, first, compute);
        let dp = p / "deconvs";
        let n = kernels.len();
        let mut cin = first;
        let mut deconvs = Vec::new();
        for (i, &k) in kernels.iter().enumerate() {
            let cout = if i + 1 == n {
                channels
            } else {
                depth << (n - i - 2)
            };
            deconvs.push(Conv::new(&(&dp / i), cin, cout, k as i64, true, compute));
            cin = cout;
        }
        ConvDecoder {
            linear,
            deconvs,
            first,
        }
    }

    /// # Shapes
    /// `feat: [N, inputs]` → mean image `[N, C, H, W]`.
    pub fn forward(&self, feat: &Tensor) -> Tensor {
        let n = feat.size()[0];
        let mut h = self.linear.forward(feat).reshape([n, self.first, 1, 1]);
        let last = self.deconvs.len() - 1;
        for (i, deconv) in self.deconvs.iter().enumerate() {
            h = deconv.forward(&h);
            if i != last {
                h = h.elu();
            }
        }
        h
    }
}
