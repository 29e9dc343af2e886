//! Writes the int8 calibration of the shipped VAE weights (or of a weights file given
//! as the argument) to stdout, in the format of `weights/vae-default.calibration`:
//!
//! `cargo run --release -p trav-encoder --example calibrate > crates/encoder/weights/vae-default.calibration`
//!
//! Run it after retraining the shipped model; a test fails until it is run.

use trav_encoder::{calibration_text, VaeEncoder, VaeWeights};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let encoder = match std::env::args().nth(1) {
        Some(path) => VaeEncoder::from_weights(&VaeWeights::load(std::path::Path::new(&path))?)?,
        None => VaeEncoder::default_model()?,
    };
    print!("{}", calibration_text(&encoder));
    Ok(())
}
