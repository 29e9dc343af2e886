//! The per-window cache of the traversability layer, stored densely over the window
//! lattice the map covers.
//!
//! Why dense: a 50 m map holds ≈ 58 000 windows and a full update touches each one a
//! few times (encode, search, merge). A grid of plain records and one latent array
//! costs no hashing and no allocation per window, iterates in row order (which the
//! merge wants), and splits into rows for the threads. When the map moves, the
//! windows both placements share are carried over row by row.

/// What the cache knows of one window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Window {
    pub state: State,
    /// Squared distance to the nearest subcluster (∞ with no model) and its index in
    /// the layer's centres.
    pub dist2: f32,
    pub nearest: Option<u32>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum State {
    /// Not seen yet (new in the map): to be encoded.
    New,
    /// Too many unknown cells to be scored.
    Refused,
    /// Encoded (and searched against every subcluster) this update.
    Fresh,
    /// Encoded before; its nearest subcluster is known.
    Searched,
}

impl Window {
    pub const NEW: Window = Window {
        state: State::New,
        dist2: f32::INFINITY,
        nearest: None,
    };

    pub fn has_latent(&self) -> bool {
        matches!(self.state, State::Fresh | State::Searched)
    }
}

/// Windows `(wx, wy)` for `wx` in `x0 .. x0 + w`, `wy` in `y0 .. y0 + h`, row-major,
/// with `dim` latent values each and the score each one last merged into the layer
/// (`-∞` for none: [`crate::merge`]).
#[derive(Clone, Debug, Default)]
pub struct Lattice {
    pub x0: i64,
    pub y0: i64,
    pub w: usize,
    pub h: usize,
    pub dim: usize,
    pub windows: Vec<Window>,
    pub latents: Vec<f32>,
    pub merged: Vec<f32>,
    /// The buffers of the placement before, reused by the next move: a fresh 7 MB of
    /// latents would page-fault on every update.
    spare: Spare,
}

#[derive(Clone, Debug, Default)]
struct Spare {
    windows: Vec<Window>,
    latents: Vec<f32>,
    merged: Vec<f32>,
}

/// Which windows a lattice holds: `x0 .. x0 + w` × `y0 .. y0 + h`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Bounds {
    pub x0: i64,
    pub y0: i64,
    pub w: usize,
    pub h: usize,
}

impl Lattice {
    pub fn bounds(&self) -> Bounds {
        Bounds {
            x0: self.x0,
            y0: self.y0,
            w: self.w,
            h: self.h,
        }
    }

    /// The cache for the windows of `x0 ..= x1` × `y0 ..= y1`, keeping what `self`
    /// knew of the windows in both.
    pub fn moved_to(self, x0: i64, y0: i64, x1: i64, y1: i64, dim: usize) -> Lattice {
        let (w, h) = ((x1 - x0 + 1).max(0) as usize, (y1 - y0 + 1).max(0) as usize);
        if (self.x0, self.y0, self.w, self.h, self.dim) == (x0, y0, w, h, dim) {
            return self;
        }
        let Spare {
            mut windows,
            mut latents,
            mut merged,
        } = self.spare;
        windows.clear();
        windows.resize(w * h, Window::NEW);
        merged.clear();
        merged.resize(w * h, f32::NEG_INFINITY);
        // A new window's latent is written before it is read: left as it was.
        latents.resize(w * h * dim, 0.0);
        let mut next = Lattice {
            x0,
            y0,
            w,
            h,
            dim,
            windows,
            latents,
            merged,
            spare: Spare {
                windows: self.windows,
                latents: self.latents,
                merged: self.merged,
            },
        };
        if self.dim != dim {
            return next;
        }
        let before = &next.spare;
        let (cx0, cx1) = (
            x0.max(self.x0),
            (x0 + w as i64).min(self.x0 + self.w as i64),
        );
        let (cy0, cy1) = (
            y0.max(self.y0),
            (y0 + h as i64).min(self.y0 + self.h as i64),
        );
        if cx0 >= cx1 || cy0 >= cy1 {
            return next;
        }
        let len = (cx1 - cx0) as usize;
        let old_index =
            |wx: i64, wy: i64| (wy - self.y0) as usize * self.w + (wx - self.x0) as usize;
        for wy in cy0..cy1 {
            let from = old_index(cx0, wy);
            let to = next.index(cx0, wy);
            next.windows[to..to + len].copy_from_slice(&before.windows[from..from + len]);
            next.merged[to..to + len].copy_from_slice(&before.merged[from..from + len]);
            next.latents[to * dim..(to + len) * dim]
                .copy_from_slice(&before.latents[from * dim..(from + len) * dim]);
        }
        next
    }

    /// Row-major index of window `(wx, wy)` (inside the lattice).
    pub fn index(&self, wx: i64, wy: i64) -> usize {
        (wy - self.y0) as usize * self.w + (wx - self.x0) as usize
    }

    /// The window at row-major index `i`.
    pub fn position(&self, i: usize) -> (i64, i64) {
        (self.x0 + (i % self.w) as i64, self.y0 + (i / self.w) as i64)
    }

    pub fn len(&self) -> usize {
        self.windows.len()
    }

    pub fn is_empty(&self) -> bool {
        self.windows.is_empty()
    }

    pub fn latent(&self, i: usize) -> &[f32] {
        &self.latents[i * self.dim..(i + 1) * self.dim]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moving_keeps_the_shared_windows_and_only_those() {
        let mut a = Lattice::default().moved_to(0, 0, 3, 2, 2);
        for i in 0..a.len() {
            a.windows[i].state = State::Searched;
            a.windows[i].dist2 = i as f32;
            a.latents[2 * i] = i as f32;
            a.merged[i] = i as f32;
        }
        let b = a.clone().moved_to(2, 1, 5, 3, 2);
        for i in 0..b.len() {
            let (wx, wy) = b.position(i);
            if wx <= 3 && wy <= 2 {
                let j = a.index(wx, wy);
                assert_eq!(b.windows[i], a.windows[j]);
                assert_eq!(b.latent(i), a.latent(j));
                assert_eq!(b.merged[i], a.merged[j]);
            } else {
                assert_eq!(b.windows[i], Window::NEW);
                assert_eq!(b.merged[i], f32::NEG_INFINITY);
            }
        }
        assert!(a
            .clone()
            .moved_to(0, 0, 3, 2, 3)
            .windows
            .iter()
            .all(|w| *w == Window::NEW));
    }
}
