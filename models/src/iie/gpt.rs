//! A GPT-2 style causal transformer (pre-LayerNorm blocks) with an optional key/value cache,
//! so imagination feeds one token at a time in O(context) instead of re-running the prefix.

use tch::nn::{self, Module};
use tch::{Kind, Tensor};

use crate::iie::causal_attention;
use crate::iie::dropout::dropout;
use crate::iie::host::{HostBlock, HostCache, HostGpt, HostNorm};
use crate::iie::layers::{layer_norm, Linear};
use crate::tensors::host_values;

#[derive(Debug)]
struct Block {
    ln1: nn::LayerNorm,
    qkv: Linear,
    proj: Linear,
    ln2: nn::LayerNorm,
    fc: Linear,
    out: Linear,
    heads: i64,
    dropout: f64,
    attention_dropout: f64,
}

/// Keys and values of every layer for the tokens seen so far (`[B, H, L, head_dim]` each).
#[derive(Debug, Default)]
pub struct KvCache {
    layers: Vec<Option<(Tensor, Tensor)>>,
}

impl KvCache {
    /// Tokens cached so far.
    pub fn len(&self) -> i64 {
        self.layers
            .first()
            .and_then(|l| l.as_ref())
            .map_or(0, |(k, _)| k.size()[2])
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The same keys and values on the host (feature-major), for [`HostGpt::step`].
    pub fn to_host(&self) -> Option<HostCache> {
        // [1, H, L, hd] -> [H, hd, L]: row h * hd + j holds feature j of head h
        let rows = |t: &Tensor| host_values(&t.select(0, 0).transpose(1, 2));
        let mut layers = Vec::with_capacity(self.layers.len());
        for layer in &self.layers {
            let (k, v) = layer.as_ref()?;
            if k.size()[0] != 1 {
                return None;
            }
            layers.push((rows(k)?, rows(v)?));
        }
        Some(HostCache::from_rows(layers, self.len() as usize))
    }
}

impl Block {
    fn new(p: &nn::Path, embed: usize, heads: usize, dropout: (f64, f64)) -> Self {
        Self {
            ln1: layer_norm(&(p / "ln1"), embed),
            qkv: Linear::new(&(p / "qkv"), embed, 3 * embed),
            proj: Linear::new(&(p / "proj"), embed, embed),
            ln2: layer_norm(&(p / "ln2"), embed),
            fc: Linear::new(&(p / "fc"), embed, 4 * embed),
            out: Linear::new(&(p / "out"), 4 * embed, embed),
            heads: heads as i64,
            dropout: dropout.0,
            attention_dropout: dropout.1,
        }
    }

    fn forward(
        &self,
        x: &Tensor,
        cache: Option<&mut Option<(Tensor, Tensor)>>,
        train: bool,
    ) -> Tensor {
        let size = x.size();
        let (b, l, d) = (size[0], size[1], size[2]);
        let hd = d / self.heads;
        let qkv = self.qkv.forward(&self.ln1.forward(x));
        let parts = qkv.split(d, -1);
        let heads = |t: &Tensor| t.view([b, l, self.heads, hd]).transpose(1, 2);
        let q = heads(&parts[0]);
        let (mut k, mut v) = (heads(&parts[1]), heads(&parts[2]));
        let mut past = 0;
        if let Some(slot) = cache {
            if let Some((pk, pv)) = slot.as_ref() {
                past = pk.size()[2];
                k = Tensor::cat(&[pk, &k], 2);
                v = Tensor::cat(&[pv, &v], 2);
            }
            *slot = Some((k.shallow_clone(), v.shallow_clone()));
        }
        let p = if train { self.dropout } else { 0.0 };
        let pa = if train { self.attention_dropout } else { 0.0 };
        let att = if l == 1 {
            Tensor::scaled_dot_product_attention::<Tensor>(&q, &k, &v, None, pa, false, None, false)
        } else if past == 0 && pa == 0.0 {
            // libtorch's kernel where the op does not apply (GPU, other kinds or head sizes)
            causal_attention::causal_attention(&q, &k, &v)
        } else if past == 0 {
            Tensor::scaled_dot_product_attention::<Tensor>(&q, &k, &v, None, pa, true, None, false)
        } else {
            // new token i (absolute past + i) sees keys 0..=past + i
            let rows = Tensor::arange(l, (Kind::Int64, x.device())).view([l, 1]) + past;
            let cols = Tensor::arange(past + l, (Kind::Int64, x.device())).view([1, past + l]);
            let mask = cols.le_tensor(&rows);
            Tensor::scaled_dot_product_attention(&q, &k, &v, Some(mask), pa, false, None, false)
        };
        let att = att.transpose(1, 2).contiguous().view([b, l, d]);
        let x = x + dropout(&self.proj.forward(&att), p, train);
        let h = self
            .out
            .forward(&self.fc.forward(&self.ln2.forward(&x)).gelu("none"));
        &x + dropout(&h, p, train)
    }
}

impl Block {
    fn to_host(&self) -> Option<HostBlock> {
        Some(HostBlock {
            ln1: HostNorm::new(&self.ln1)?,
            qkv: self.qkv.to_host()?,
            proj: self.proj.to_host()?,
            ln2: HostNorm::new(&self.ln2)?,
            fc: self.fc.to_host()?,
            out: self.out.to_host()?,
        })
    }
}

/// The transformer trunk: blocks, then a final LayerNorm.
#[derive(Debug)]
pub struct Gpt {
    blocks: Vec<Block>,
    ln_f: nn::LayerNorm,
}

impl Gpt {
    /// `dropout` = (residual/MLP dropout, attention-weight dropout).
    pub fn new(
        p: &nn::Path,
        layers: usize,
        embed: usize,
        heads: usize,
        dropout: (f64, f64),
    ) -> Self {
        Self {
            blocks: (0..layers)
                .map(|i| Block::new(&(p / format!("block{i}")), embed, heads, dropout))
                .collect(),
            ln_f: layer_norm(&(p / "ln_f"), embed),
        }
    }

    /// Whole-sequence causal pass: `[B, L, D] -> [B, L, D]`.
    pub fn forward(&self, x: &Tensor, train: bool) -> Tensor {
        let mut h = x.shallow_clone();
        for b in &self.blocks {
            h = b.forward(&h, None, train);
        }
        self.ln_f.forward(&h)
    }

    /// A host copy of the weights for one-token-at-a-time inference without libtorch ops.
    pub fn to_host(&self) -> Option<HostGpt> {
        let first = self.blocks.first()?;
        let embed = first.proj.to_host()?.output();
        let blocks = self
            .blocks
            .iter()
            .map(Block::to_host)
            .collect::<Option<_>>()?;
        Some(HostGpt::new(
            blocks,
            HostNorm::new(&self.ln_f)?,
            first.heads as usize,
            embed,
        ))
    }

    /// Appends `x` (`[B, l, D]`) to the cached context and returns its outputs (eval mode).
    pub fn forward_cached(&self, x: &Tensor, cache: &mut KvCache) -> Tensor {
        if cache.layers.len() != self.blocks.len() {
            cache.layers = (0..self.blocks.len()).map(|_| None).collect();
        }
        let mut h = x.shallow_clone();
        for (b, slot) in self.blocks.iter().zip(cache.layers.iter_mut()) {
            h = b.forward(&h, Some(slot), false);
        }
        self.ln_f.forward(&h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    #[test]
    fn cached_token_by_token_matches_the_whole_sequence_pass() {
        tch::manual_seed(0);
        let vs = nn::VarStore::new(Device::Cpu);
        let gpt = Gpt::new(&vs.root(), 2, 16, 4, (0.1, 0.1));
        let x = Tensor::randn([1, 7, 16], (Kind::Float, Device::Cpu));
        let full = tch::no_grad(|| gpt.forward(&x, false));
        let mut cache = KvCache::default();
        let head = tch::no_grad(|| gpt.forward_cached(&x.narrow(1, 0, 3), &mut cache));
        let mid = tch::no_grad(|| gpt.forward_cached(&x.narrow(1, 3, 2), &mut cache));
        let mut outs = vec![head, mid];
        for i in 5..7 {
            outs.push(tch::no_grad(|| {
                gpt.forward_cached(&x.narrow(1, i, 1), &mut cache)
            }));
        }
        assert_eq!(cache.len(), 7);
        let stepped = Tensor::cat(&outs, 1);
        let diff = f64::try_from((full - stepped).abs().max()).unwrap();
        assert!(diff < 1e-5, "{diff}");
    }

    #[test]
    fn host_steps_match_the_whole_sequence_pass_from_a_prefilled_cache() {
        tch::manual_seed(3);
        let vs = nn::VarStore::new(Device::Cpu);
        let gpt = Gpt::new(&vs.root(), 3, 32, 4, (0.1, 0.1));
        let x = Tensor::randn([1, 40, 32], (Kind::Float, Device::Cpu));
        let full = tch::no_grad(|| gpt.forward(&x, false));
        let mut cache = KvCache::default();
        let prefix = tch::no_grad(|| gpt.forward_cached(&x.narrow(1, 0, 25), &mut cache));
        let mut host_cache = cache.to_host().unwrap();
        assert_eq!(host_cache.len(), 25);
        let mut host = gpt.to_host().unwrap();
        let xs = Vec::<f32>::try_from(&x.view([-1])).unwrap();
        let want = Vec::<f32>::try_from(&full.view([-1])).unwrap();
        let mut out = vec![0f32; 32];
        for i in 25..40 {
            host.step(&xs[i * 32..(i + 1) * 32], &mut host_cache, &mut out);
            for (g, w) in out.iter().zip(&want[i * 32..(i + 1) * 32]) {
                assert!((g - w).abs() < 1e-5, "token {i}: {g} vs {w}");
            }
        }
        assert_eq!(host_cache.len(), 40);
        // and from an empty cache, token by token from the start
        let mut host_cache = KvCache::default().to_host().unwrap();
        for i in 0..25 {
            host.step(&xs[i * 32..(i + 1) * 32], &mut host_cache, &mut out);
        }
        let want = Vec::<f32>::try_from(&prefix.select(1, 24).view([-1])).unwrap();
        for (g, w) in out.iter().zip(&want) {
            assert!((g - w).abs() < 1e-5, "{g} vs {w}");
        }
    }

    #[test]
    fn outputs_do_not_depend_on_future_tokens() {
        tch::manual_seed(0);
        let vs = nn::VarStore::new(Device::Cpu);
        let gpt = Gpt::new(&vs.root(), 2, 16, 4, (0.0, 0.0));
        let x = Tensor::randn([2, 6, 16], (Kind::Float, Device::Cpu));
        let y = x.copy();
        let _ = y.narrow(1, 4, 2).fill_(3.0);
        let (a, b) = tch::no_grad(|| (gpt.forward(&x, false), gpt.forward(&y, false)));
        let diff = f64::try_from((a.narrow(1, 0, 4) - b.narrow(1, 0, 4)).abs().max()).unwrap();
        assert!(diff < 1e-6, "{diff}");
        let later = f64::try_from((a.narrow(1, 4, 2) - b.narrow(1, 4, 2)).abs().max()).unwrap();
        assert!(later > 1e-3);
    }
}
