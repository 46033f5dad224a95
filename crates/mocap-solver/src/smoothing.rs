/*!
Savitzky-Golay smoothing over time, the optional post-filter of the Holden baseline (the
paper smooths Holden's per-frame output this way; Holden 2018 does the same).

Each channel's value at a frame is replaced by the value at that frame of the least-squares
polynomial of degree `order` fitted to the `2 half_width + 1` frames around it. At the ends
of a take the window is cut to the frames that exist (the fit is then one-sided), so the
first and last frames are smoothed too and no frame is dropped.

Written by hand: the filter is a few small least-squares solves, and the signal-processing
crates that have it bring FFT stacks this crate does not need.
*/

/// Settings of the filter.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SavitzkyGolay {
    /// Frames on each side of the smoothed one.
    pub half_width: usize,
    /// Degree of the fitted polynomial.
    pub order: usize,
}

impl Default for SavitzkyGolay {
    /// 15 frames (a quarter second at 60 Hz), quadratic.
    fn default() -> Self {
        SavitzkyGolay { half_width: 7, order: 2 }
    }
}

impl SavitzkyGolay {
    /// The weights that give the fitted value at offset `at` from a window of `len`
    /// samples starting at offset 0.
    fn weights(&self, len: usize, at: usize) -> Vec<f64> {
        let degree = self.order.min(len.saturating_sub(1));
        let n = degree + 1;
        // Normal equations A^T A c = A^T y with A[i][k] = (i - at)^k: the fitted value at `at`
        // is c[0] = e0^T (A^T A)^-1 A^T y, so the weights are row 0 of (A^T A)^-1 A^T.
        let x = |i: usize| i as f64 - at as f64;
        let mut ata = vec![vec![0.0f64; n]; n];
        for i in 0..len {
            for (r, row) in ata.iter_mut().enumerate() {
                for (c, v) in row.iter_mut().enumerate() {
                    *v += x(i).powi((r + c) as i32);
                }
            }
        }
        // Solve (A^T A) z = e0 by Gauss-Jordan with partial pivoting (A^T A is symmetric).
        let mut m: Vec<Vec<f64>> = ata
            .into_iter()
            .enumerate()
            .map(|(r, mut row)| {
                row.push(if r == 0 { 1.0 } else { 0.0 });
                row
            })
            .collect();
        for col in 0..n {
            let pivot = (col..n).max_by(|&a, &b| m[a][col].abs().total_cmp(&m[b][col].abs())).unwrap_or(col);
            m.swap(col, pivot);
            let p = m[col][col];
            if p.abs() < 1e-12 {
                continue;
            }
            for v in m[col].iter_mut() {
                *v /= p;
            }
            for r in 0..n {
                if r != col {
                    let f = m[r][col];
                    let pivot_row = m[col].clone();
                    for (v, pv) in m[r].iter_mut().zip(pivot_row) {
                        *v -= f * pv;
                    }
                }
            }
        }
        let z: Vec<f64> = m.iter().map(|row| row[n]).collect();
        (0..len).map(|i| (0..n).map(|k| z[k] * x(i).powi(k as i32)).sum()).collect()
    }

    /// Smooths `values` in place: `frames` rows of `channels` values, row-major.
    ///
    /// # Panics
    /// If `values` is not `frames * channels` long.
    pub fn apply(&self, values: &mut [f32], channels: usize) {
        assert!(channels > 0 && values.len().is_multiple_of(channels), "not a whole number of frames");
        let frames = values.len() / channels;
        let mut stream = self.stream(channels, frames);
        let mut done = 0;
        for f in 0..frames {
            // A smoothed row comes back only after the rows it reads are in the stream.
            let row = values[f * channels..(f + 1) * channels].to_vec();
            stream.push(&row, |smoothed| {
                values[done * channels..(done + 1) * channels].copy_from_slice(smoothed);
                done += 1;
            });
        }
    }

    /// A smoother of a take of `frames` rows of `channels` values fed one row at a time
    /// ([`SmoothingStream::push`]): it holds `2 half_width + 1` rows, not the take.
    pub fn stream(&self, channels: usize, frames: usize) -> SmoothingStream {
        let slots = 2 * self.half_width + 1;
        SmoothingStream {
            filter: *self,
            channels,
            frames,
            interior: self.weights(slots, self.half_width),
            ring: vec![0.0; slots * channels],
            row: vec![0.0; channels],
            pushed: 0,
            emitted: 0,
        }
    }
}

/// Smooths a take row by row ([`SavitzkyGolay::stream`]); the same values as
/// [`SavitzkyGolay::apply`] on the whole take.
pub struct SmoothingStream {
    filter: SavitzkyGolay,
    channels: usize,
    frames: usize,
    interior: Vec<f64>,
    /// The last `2 half_width + 1` rows pushed, row `g` at slot `g % slots`.
    ring: Vec<f32>,
    row: Vec<f32>,
    pushed: usize,
    emitted: usize,
}

impl SmoothingStream {
    /// Adds the take's next row and hands `emit` every row that can now be smoothed, in
    /// order: row `f` once row `f + half_width` is in (at the take's end, all the rest).
    ///
    /// # Panics
    /// If `row` is not `channels` long or the take's `frames` rows are already in.
    pub fn push(&mut self, row: &[f32], mut emit: impl FnMut(&[f32])) {
        let (c, h, slots) = (self.channels, self.filter.half_width, self.ring.len() / self.channels);
        assert!(row.len() == c && self.pushed < self.frames, "a row too many or of the wrong width");
        let slot = (self.pushed % slots) * c;
        self.ring[slot..slot + c].copy_from_slice(row);
        self.pushed += 1;
        let ready = if self.pushed == self.frames { self.frames } else { self.pushed.saturating_sub(h) };
        while self.emitted < ready {
            let f = self.emitted;
            let (start, end) = (f.saturating_sub(h), (f + h + 1).min(self.frames));
            let edge;
            let weights = if end - start == self.interior.len() {
                &self.interior
            } else {
                edge = self.filter.weights(end - start, f - start);
                &edge
            };
            for (k, out) in self.row.iter_mut().enumerate() {
                *out =
                    (start..end).zip(weights).map(|(g, w)| w * f64::from(self.ring[(g % slots) * c + k])).sum::<f64>()
                        as f32;
            }
            emit(&self.row);
            self.emitted += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classic_five_point_quadratic_weights() {
        // The textbook 5-point quadratic Savitzky-Golay weights: (-3, 12, 17, 12, -3) / 35.
        let w = SavitzkyGolay { half_width: 2, order: 2 }.weights(5, 2);
        for (got, want) in w.iter().zip([-3.0, 12.0, 17.0, 12.0, -3.0]) {
            assert!((got - want / 35.0).abs() < 1e-12, "{w:?}");
        }
    }

    #[test]
    fn polynomials_of_the_order_pass_unchanged_even_at_the_ends() {
        let mut v: Vec<f32> = (0..40).map(|t| 0.5 + 0.1 * t as f32 - 0.002 * (t * t) as f32).collect();
        let original = v.clone();
        SavitzkyGolay { half_width: 5, order: 2 }.apply(&mut v, 1);
        for (a, b) in v.iter().zip(&original) {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
    }

    #[test]
    fn smoothing_in_place_reads_every_frame_as_it_was() {
        // Each output frame is the filter of the untouched input, as if read from a copy.
        let filter = SavitzkyGolay { half_width: 3, order: 2 };
        let (frames, channels) = (23, 2);
        let input: Vec<f32> = (0..frames * channels).map(|i| ((i * 7919) % 101) as f32 / 10.0).collect();
        let mut smoothed = input.clone();
        filter.apply(&mut smoothed, channels);
        for f in 0..frames {
            let (start, end) = (f.saturating_sub(3), (f + 4).min(frames));
            let weights = filter.weights(end - start, f - start);
            for c in 0..channels {
                let want: f64 = (start..end).zip(&weights).map(|(g, w)| w * f64::from(input[g * channels + c])).sum();
                assert_eq!(smoothed[f * channels + c], want as f32, "frame {f}, channel {c}");
            }
        }
    }

    #[test]
    fn noise_is_reduced() {
        let noisy: Vec<f32> = (0..200).map(|t| if t % 2 == 0 { 0.01 } else { -0.01 }).collect();
        let mut v = noisy.clone();
        SavitzkyGolay::default().apply(&mut v, 1);
        let rms = |x: &[f32]| (x.iter().map(|v| v * v).sum::<f32>() / x.len() as f32).sqrt();
        assert!(rms(&v[10..190]) < 0.2 * rms(&noisy), "{}", rms(&v));
    }
}
