//! DreamerV2's convolutional encoder and transposed-convolutional decoder for 64×64 images.

use tch::nn::{Init, Path};
use tch::Tensor;

use super::{glorot_bound, Compute, Linear};

/// A convolution (or transposed convolution) with no padding, Glorot-uniform kernel and zero
/// bias.
#[derive(Debug)]
struct Conv {
    weight: Tensor,
    bias: Tensor,
    stride: i64,
    transposed: bool,
    compute: Compute,
}

/// (kernel, stride) per conv layer, from the config's two lists (validated to be as long).
pub(crate) fn layers(kernels: &[usize], strides: &[usize]) -> Vec<(usize, usize)> {
    kernels
        .iter()
        .copied()
        .zip(strides.iter().copied())
        .collect()
}

/// The side of a "valid" convolution's output, or `None` when the kernel does not fit.
pub fn conv_out(size: i64, kernel: i64, stride: i64) -> Option<i64> {
    (size >= kernel).then(|| (size - kernel) / stride + 1)
}

/// The side of a transposed convolution's output (no padding, no output padding).
pub fn deconv_out(size: i64, kernel: i64, stride: i64) -> i64 {
    (size - 1) * stride + kernel
}

/// The side a transposed-conv decoder must start from to end exactly at `image`: its layers
/// (kernel, stride) walked back from the image, `None` where no whole side does.
pub fn start_side(image: i64, decoder: &[(usize, usize)]) -> Option<i64> {
    decoder.iter().rev().try_fold(image, |side, &(k, s)| {
        let (k, s) = (k as i64, s as i64);
        (side >= k && (side - k) % s == 0).then(|| (side - k) / s + 1)
    })
}

/// Whether the encoder's layers (kernel, stride) fit a square image of side `image` and the
/// decoder's, from a `start`-sided image, end exactly at that side; the error names the layer
/// and the sides.
pub fn check_geometry(
    image: i64,
    encoder: &[(usize, usize)],
    start: i64,
    decoder: &[(usize, usize)],
) -> Result<(), String> {
    let mut side = image;
    for (i, &(k, s)) in encoder.iter().enumerate() {
        side = conv_out(side, k as i64, s as i64).ok_or_else(|| {
            format!("encoder layer {i}'s kernel {k} is larger than its {side}×{side} input")
        })?;
    }
    let mut sides = vec![start];
    for &(k, s) in decoder {
        sides.push(deconv_out(
            *sides.last().expect("start"),
            k as i64,
            s as i64,
        ));
    }
    let end = *sides.last().expect("start");
    if end != image {
        let path: Vec<String> = sides.iter().map(|s| s.to_string()).collect();
        return Err(format!(
            "the decoder makes {end}×{end} images ({}), not {image}×{image}",
            path.join(" → ")
        ));
    }
    Ok(())
}

impl Conv {
    fn new(
        p: &Path,
        (cin, cout): (i64, i64),
        (k, stride): (i64, i64),
        transposed: bool,
        compute: Compute,
    ) -> Self {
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
            stride,
            transposed,
            compute,
        }
    }

    /// # Shapes
    /// `x: [N, C_in, H, W]` → `[N, C_out, H', W']`.
    fn forward(&self, x: &Tensor) -> Tensor {
        let c = self.compute;
        let (x, w, b) = (c.cast(x), c.cast(&self.weight), c.cast(&self.bias));
        let y = if self.tiles() {
            self.forward_tiles(&x, &w, &b)
        } else {
            let s = [self.stride, self.stride];
            if self.transposed {
                x.conv_transpose2d(&w, Some(&b), s, [0, 0], [0, 0], 1, [1, 1])
            } else {
                x.conv2d(&w, Some(&b), s, [0, 0], [1, 1], 1)
            }
        };
        c.back(y)
    }

    /// Whether the kernel equals the stride, so that every input pixel meets the kernel once:
    /// the layer is then one matrix product over non-overlapping tiles.
    fn tiles(&self) -> bool {
        self.weight.size()[2] == self.stride
    }

    /// The same maths as `conv2d` / `conv_transpose2d` when the kernel equals the stride, as a
    /// product of `[pixels, C·k·k]` tiles with the kernel (oneDNN's strided kernels spend
    /// most of their time finding kernel ranges at kernel 8, stride 8). The sums run in
    /// another order, so values differ from the convolution's in the last bits.
    fn forward_tiles(&self, x: &Tensor, w: &Tensor, b: &Tensor) -> Tensor {
        let (k, size) = (self.stride, x.size());
        let (n, cin, h, wd) = (size[0], size[1], size[2], size[3]);
        if self.transposed {
            let cout = w.size()[1];
            let cells = x.permute([0, 2, 3, 1]).reshape([n * h * wd, cin]);
            cells
                .matmul(&w.reshape([cin, cout * k * k]))
                .reshape([n, h, wd, cout, k, k])
                .permute([0, 3, 1, 4, 2, 5])
                .reshape([n, cout, h * k, wd * k])
                + b.reshape([1, cout, 1, 1])
        } else {
            let cout = w.size()[0];
            let (oh, ow) = (h / k, wd / k);
            let x = x.narrow(2, 0, oh * k).narrow(3, 0, ow * k);
            let tiles = x
                .reshape([n, cin, oh, k, ow, k])
                .permute([0, 2, 4, 1, 3, 5])
                .reshape([n * oh * ow, cin * k * k]);
            tiles
                .matmul(&w.reshape([cout, cin * k * k]).tr())
                .g_add(b)
                .reshape([n, oh, ow, cout])
                .permute([0, 3, 1, 2])
        }
    }
}

/// "Valid" convolutions with `depth · 2^i` channels and ELU (`convs.{i}`), flattened. With
/// depth 48, kernels 4,4,4,4 and stride 2 each (DreamerV2's) a 64×64 image becomes 31, 14, 6, 2
/// pixels and the embedding has 384·2·2 = 1536 values; one layer of kernel and stride 8 (the
/// `macrogrid-cpu` preset's) reads each 8×8 tile of a MacroGrid frame on its own.
#[derive(Debug)]
pub struct ConvEncoder {
    convs: Vec<Conv>,
    embed: i64,
}

impl ConvEncoder {
    /// The geometry must fit the image (checked by [`check_geometry`] first): a kernel larger
    /// than its input panics.
    pub fn new(
        p: &Path,
        channels: i64,
        image: i64,
        depth: i64,
        layers: &[(usize, usize)],
        compute: Compute,
    ) -> Self {
        let cp = p / "convs";
        let (mut cin, mut size) = (channels, image);
        let mut convs = Vec::new();
        for (i, &(k, s)) in layers.iter().enumerate() {
            let (k, s) = (k as i64, s as i64);
            let cout = depth << i;
            convs.push(Conv::new(&(&cp / i), (cin, cout), (k, s), false, compute));
            cin = cout;
            size = conv_out(size, k, s).expect("the encoder's kernels fit the image");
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

    /// The first layer's kernel, weight `[C_out, C, k, k]` and bias `[C_out]` when it is a
    /// tile layer (kernel = stride) in f32: its product can then run by hand over the frames'
    /// tiles (`world_model/image.rs`), and [`Self::forward_from_first`] goes on from it.
    pub fn first_tile(&self) -> Option<(i64, &Tensor, &Tensor)> {
        let first = self.convs.first()?;
        (first.tiles() && first.compute == Compute::F32).then_some((
            first.stride,
            &first.weight,
            &first.bias,
        ))
    }

    /// [`Self::forward`] from the first layer's output before its activation, computed
    /// elsewhere tile by tile: row `(n·rows + i)·cols + j` is pixel `(i, j)` of image `n`.
    ///
    /// # Shapes
    /// `pre: [N·rows·cols, C_out]` → `[N, embed]`.
    pub fn forward_from_first(&self, pre: &Tensor, (rows, cols): (i64, i64)) -> Tensor {
        let cout = pre.size()[1];
        let n = pre.size()[0] / (rows * cols);
        let mut h = pre
            .reshape([n, rows, cols, cout])
            .permute([0, 3, 1, 2])
            .elu();
        for conv in &self.convs[1..] {
            h = conv.forward(&h).elu();
        }
        h.flatten(1, -1)
    }
}

/// `linear` to a `start.1`-channel image of side `start.0` (DreamerV2: `32·depth` channels,
/// 1×1), then transposed convolutions (`deconvs.{i}`) with `2^(L−i−2)·depth` channels and ELU,
/// the last one to the image's channels without activation: DreamerV2's kernels 5,5,6,6 with
/// stride 2 give 5, 13, 30, 64 pixels.
#[derive(Debug)]
pub struct ConvDecoder {
    linear: Linear,
    deconvs: Vec<Conv>,
    /// Side and channels of the linear layer's image.
    start: (i64, i64),
}

impl ConvDecoder {
    pub fn new(
        p: &Path,
        inputs: i64,
        channels: i64,
        depth: i64,
        start: (i64, i64),
        layers: &[(usize, usize)],
        compute: Compute,
    ) -> Self {
        let (side, first) = start;
        let linear = Linear::new(&(p / "linear"), inputs, first * side * side, compute);
        let dp = p / "deconvs";
        let n = layers.len();
        let mut cin = first;
        let mut deconvs = Vec::new();
        for (i, &(k, s)) in layers.iter().enumerate() {
            let cout = if i + 1 == n {
                channels
            } else {
                depth << (n - i - 2)
            };
            let ks = (k as i64, s as i64);
            deconvs.push(Conv::new(&(&dp / i), (cin, cout), ks, true, compute));
            cin = cout;
        }
        ConvDecoder {
            linear,
            deconvs,
            start,
        }
    }

    /// # Shapes
    /// `feat: [N, inputs]` → mean image `[N, C, H, W]`.
    pub fn forward(&self, feat: &Tensor) -> Tensor {
        let h = self.forward_hidden(feat);
        self.deconvs[self.deconvs.len() - 1].forward(&h)
    }

    /// The side of the last layer's input image.
    pub fn hidden_side(&self) -> i64 {
        let n = self.deconvs.len();
        self.deconvs[..n - 1].iter().fold(self.start.0, |side, d| {
            deconv_out(side, d.weight.size()[2], d.stride)
        })
    }

    /// Every layer but the last: the input of the last transposed convolution.
    ///
    /// # Shapes
    /// `feat: [N, inputs]` → `[N, C_last_in, h, w]`.
    pub fn forward_hidden(&self, feat: &Tensor) -> Tensor {
        let n = feat.size()[0];
        let (side, first) = self.start;
        let mut h = self.linear.forward(feat).reshape([n, first, side, side]);
        for deconv in &self.deconvs[..self.deconvs.len() - 1] {
            h = deconv.forward(&h).elu();
        }
        h
    }

    /// The last layer's kernel, weight `[C_in, C_out, k, k]` and bias `[C_out]` when it is a
    /// tile layer in f32: its product and the image likelihood can then run by hand
    /// (`world_model/image.rs`).
    pub fn last_tile(&self) -> Option<(i64, &Tensor, &Tensor)> {
        let last = self.deconvs.last()?;
        (last.tiles() && last.compute == Compute::F32).then_some((
            last.stride,
            &last.weight,
            &last.bias,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{nn, Device, Kind};

    /// A tile layer (kernel = stride) gives the convolution's values and gradients, for both
    /// kinds, a ragged input side (dropped pixels) and the 1×1 case.
    #[test]
    fn tile_layers_equal_the_convolutions_forward_and_backward() {
        tch::manual_seed(3);
        for (transposed, cin, cout, k, side) in [
            (false, 3, 5, 4, 12),
            (false, 3, 4, 4, 14),
            (false, 6, 2, 1, 5),
            (true, 5, 3, 4, 3),
            (true, 4, 4, 1, 6),
        ] {
            let vs = nn::VarStore::new(Device::Cpu);
            let conv = Conv::new(&vs.root(), (cin, cout), (k, k), transposed, Compute::F32);
            tch::no_grad(|| {
                let _ = conv.bias.shallow_clone().uniform_(-0.5, 0.5);
            });
            let x = Tensor::randn([2, cin, side, side], (Kind::Float, Device::Cpu))
                .set_requires_grad(true);
            let ours = conv.forward(&x);
            let s = [k, k];
            let theirs = if transposed {
                x.conv_transpose2d(&conv.weight, Some(&conv.bias), s, [0, 0], [0, 0], 1, [1, 1])
            } else {
                x.conv2d(&conv.weight, Some(&conv.bias), s, [0, 0], [1, 1], 1)
            };
            assert_eq!(ours.size(), theirs.size(), "{transposed} k{k}");
            let close = |a: &Tensor, b: &Tensor| {
                let d = (a - b).abs().max().double_value(&[]);
                assert!(d < 1e-5, "{transposed} k{k}: max difference {d}");
            };
            close(&ours, &theirs);
            let g = Tensor::randn(ours.size(), (Kind::Float, Device::Cpu));
            let grads = |y: &Tensor| {
                let v = [&x, &conv.weight, &conv.bias];
                Tensor::run_backward(&[(y * &g).sum(Kind::Float)], &v, false, false)
            };
            for (a, b) in grads(&ours).iter().zip(grads(&theirs).iter()) {
                close(a, b);
            }
        }
    }

    #[test]
    fn dreamer_and_tile_geometries_fit_64x64_and_mismatches_name_the_layer() {
        let dreamer_enc = [(4, 2), (4, 2), (4, 2), (4, 2)];
        let dreamer_dec = [(5, 2), (5, 2), (6, 2), (6, 2)];
        assert_eq!(check_geometry(64, &dreamer_enc, 1, &dreamer_dec), Ok(()));
        assert_eq!(check_geometry(64, &[(8, 8)], 8, &[(1, 1), (8, 8)]), Ok(()));
        assert_eq!(
            check_geometry(32, &dreamer_enc, 1, &dreamer_dec),
            Err("encoder layer 3's kernel 4 is larger than its 2×2 input".into())
        );
        assert_eq!(check_geometry(64, &[(8, 8)], 1, &dreamer_dec), Ok(()));
        assert_eq!(
            check_geometry(48, &[(8, 8)], 1, &dreamer_dec),
            Err("the decoder makes 64×64 images (1 → 5 → 13 → 30 → 64), not 48×48".into())
        );
    }

    /// The start side walked back from the image: DreamerV2's 1 at 64, the tile decoder's grid
    /// side at each MacroGrid size, none where a layer does not divide.
    #[test]
    fn start_side_is_the_grid_the_decoder_paints_from() {
        let dreamer_dec = [(5, 2), (5, 2), (6, 2), (6, 2)];
        let tiles = [(1, 1), (8, 8)];
        assert_eq!(start_side(64, &dreamer_dec), Some(1));
        for (image, grid) in [(64, 8), (48, 6), (40, 5)] {
            assert_eq!(start_side(image, &tiles), Some(grid));
            assert_eq!(check_geometry(image, &[(8, 8)], grid, &tiles), Ok(()));
        }
        assert_eq!(start_side(44, &tiles), None);
        assert_eq!(start_side(48, &dreamer_dec), None);
        assert_eq!(start_side(4, &tiles), None);
    }
}
