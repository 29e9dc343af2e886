//! AdamW with state that can be saved and restored, so a resumed run continues exactly
//! where it stopped (candle's own AdamW keeps its moments private).

use candle_core::{Result, Tensor, Var};

/// One trainable variable with its first and second moment estimates.
pub struct Slot {
    pub name: String,
    pub var: Var,
    pub m: Tensor,
    pub v: Tensor,
}

pub struct AdamW {
    pub slots: Vec<Slot>,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    pub weight_decay: f64,
    /// Updates applied so far (bias correction uses it).
    pub step: u64,
}

impl AdamW {
    /// `vars` must be sorted by name (the checkpoint order).
    pub fn new(vars: Vec<(String, Var)>, weight_decay: f64) -> Result<Self> {
        let slots = vars
            .into_iter()
            .map(|(name, var)| {
                let zeros = var.as_tensor().zeros_like()?;
                Ok(Slot {
                    name,
                    m: zeros.clone(),
                    v: zeros,
                    var,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(AdamW {
            slots,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay,
            step: 0,
        })
    }

    /// One decoupled-weight-decay Adam update at learning rate `lr`.
    pub fn step(&mut self, grads: &candle_core::backprop::GradStore, lr: f64) -> Result<()> {
        self.step += 1;
        let t = self.step as i32;
        let c1 = 1.0 - self.beta1.powi(t);
        let c2 = 1.0 - self.beta2.powi(t);
        for slot in &mut self.slots {
            let Some(g) = grads.get(&slot.var) else {
                continue;
            };
            // Detached: a gradient carries its backward graph, and moments that kept
            // it would chain every step's graph to the next (unbounded memory).
            let g = g.detach();
            slot.m = ((&slot.m * self.beta1)? + (&g * (1.0 - self.beta1))?)?.detach();
            slot.v = ((&slot.v * self.beta2)? + (g.sqr()? * (1.0 - self.beta2))?)?.detach();
            let m_hat = (&slot.m / c1)?;
            let v_hat = (&slot.v / c2)?;
            let update = (m_hat / (v_hat.sqrt()? + self.eps)?)?;
            let theta = slot.var.as_tensor();
            // Decay kernels and matrices only: shrinking biases and batch-norm scales
            // regularises nothing and shifts activations.
            let decay = if theta.rank() >= 2 {
                self.weight_decay
            } else {
                0.0
            };
            let decayed = (theta * (1.0 - lr * decay))?;
            slot.var.set(&(decayed - (update * lr)?)?)?;
        }
        Ok(())
    }
}
