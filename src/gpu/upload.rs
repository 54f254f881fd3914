//! The persistent upload buffer: everything an iteration sends to the device goes through
//! one buffer, made once per run.
//!
//! # How it works
//! The buffer (`MAP_WRITE | COPY_SRC`, sized once for the largest iteration) is mapped for
//! writing between iterations. [`Upload::fill`] writes an iteration's parts (the
//! constants, the lattice positions, the bucket grid) one after another into the mapped
//! range, unmaps it, and records one `copy_buffer_to_buffer` per part into the
//! iteration's command encoder, so the copies run in the same submission as the stages
//! that read them. After the submission, [`Upload::request_map`] asks for the buffer to be
//! mapped again; the request completes in the same wait as the read-back of the results
//! (one `device.poll`), so the next fill finds it mapped without a wait of its own. Unlike
//! `queue.write_buffer`, which makes a staging buffer inside wgpu per call, nothing is
//! allocated per iteration. A fill that finds no map requested (the first after an error
//! between a fill and its read-back) maps the buffer and waits for it: [`Fill::waited`].
//!
//! The GPU backend holds two such buffers and fills one that is mapped
//! ([`Upload::ready`]): a batch submitted while the batch before it is still in flight
//! (`Backend::submit_batch`) cannot write into the buffer that batch's copies read, whose
//! map completes only in that batch's read-back, so consecutive batches alternate.

use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, TryRecvError};
use std::time::Duration;

use crate::{Error, Result};

/// Where the upload buffer stands between iterations.
enum State {
    /// Mapped for writing: the next fill writes straight into it.
    Mapped,
    /// A map asked for after the last fill's submission, not yet seen to complete.
    Pending(Receiver<std::result::Result<(), wgpu::BufferAsyncError>>),
    /// Neither mapped nor asked for.
    Unmapped,
}

/// The persistent upload buffer of one backend.
pub struct Upload {
    buffer: wgpu::Buffer,
    state: State,
    timeout: Duration,
}

/// What one [`Upload::fill`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fill {
    /// Bytes written into the buffer (and copied to the parts' buffers).
    pub bytes: u64,
    /// Whether the fill had to map the buffer and wait for it.
    pub waited: bool,
}

impl Upload {
    /// A buffer of `size` bytes (rounded up to a multiple of 4), mapped at creation;
    /// `timeout` bounds a wait for its map.
    pub fn new(device: &wgpu::Device, size: u64, timeout: Duration) -> Self {
        let size = size.max(16).next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT);
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("upload"),
            size,
            usage: wgpu::BufferUsages::MAP_WRITE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: true,
        });
        Upload {
            buffer,
            state: State::Mapped,
            timeout,
        }
    }

    /// Bytes the buffer holds.
    pub fn size(&self) -> u64 {
        self.buffer.size()
    }

    /// Asks for the buffer to be mapped for writing once the submissions that copy from it
    /// are done; the next `device.poll` that waits for them completes it. Does nothing
    /// when it is mapped or already asked for.
    pub fn request_map(&mut self) {
        if let State::Unmapped = self.state {
            let (sender, receiver) = channel();
            self.buffer.map_async(wgpu::MapMode::Write, .., move |r| {
                let _ = sender.send(r);
            });
            self.state = State::Pending(receiver);
        }
    }

    /// Whether the buffer is mapped for writing now, without waiting: asks for its map if
    /// nobody did, and takes a request that a poll has completed. A fill of a buffer that
    /// is not ready waits for the submissions that copy from it.
    pub fn ready(&mut self) -> Result<bool> {
        self.request_map();
        let State::Pending(receiver) = &self.state else {
            return Ok(true);
        };
        match receiver.try_recv() {
            Ok(r) => {
                r.map_err(|e| Error::Gpu(format!("mapping the upload buffer: {e}")))?;
                self.state = State::Mapped;
                Ok(true)
            }
            Err(TryRecvError::Empty) => Ok(false),
            Err(TryRecvError::Disconnected) => {
                Err(Error::Gpu("the upload buffer's map was dropped".into()))
            }
        }
    }

    /// Makes sure the buffer is mapped: a completed request is taken as it is; otherwise
    /// the device is polled until the map completes. Returns whether it waited.
    fn ensure_mapped(&mut self, device: &wgpu::Device) -> Result<bool> {
        self.request_map();
        let State::Pending(receiver) = &self.state else {
            return Ok(false);
        };
        let (result, waited) = match receiver.try_recv() {
            Ok(r) => (r, false),
            Err(TryRecvError::Disconnected) => {
                return Err(Error::Gpu("the upload buffer's map was dropped".into()))
            }
            Err(TryRecvError::Empty) => {
                device
                    .poll(wgpu::PollType::Wait {
                        submission_index: None,
                        timeout: Some(self.timeout),
                    })
                    .map_err(|e| Error::Gpu(format!("waiting for the upload buffer: {e}")))?;
                match receiver.recv_timeout(self.timeout) {
                    Ok(r) => (r, true),
                    Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => {
                        return Err(Error::Gpu("the upload buffer's map never completed".into()))
                    }
                }
            }
        };
        result.map_err(|e| Error::Gpu(format!("mapping the upload buffer: {e}")))?;
        self.state = State::Mapped;
        Ok(waited)
    }

    /// Writes each part's bytes, one after another from offset 0, into the buffer, unmaps
    /// it, and records into `encoder` the copy of each part to offset 0 of its buffer.
    /// Every part's length must be a multiple of 4 and the parts must fit the buffer.
    pub fn fill(
        &mut self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        parts: &[(&wgpu::Buffer, &[u8])],
    ) -> Result<Fill> {
        let total: u64 = parts.iter().map(|(_, bytes)| bytes.len() as u64).sum();
        if total > self.size()
            || parts
                .iter()
                .any(|(_, bytes)| bytes.len() as u64 % wgpu::COPY_BUFFER_ALIGNMENT != 0)
        {
            return Err(Error::Gpu(format!(
                "an upload of {total} bytes does not fit the {}-byte upload buffer in 4-byte parts",
                self.size()
            )));
        }
        let waited = self.ensure_mapped(device)?;
        {
            let mut view = self
                .buffer
                .get_mapped_range_mut(..)
                .map_err(|e| Error::Gpu(format!("writing the upload buffer: {e}")))?;
            let mut at = 0usize;
            for (_, bytes) in parts {
                view.slice(at..at + bytes.len()).copy_from_slice(bytes);
                at += bytes.len();
            }
        }
        self.buffer.unmap();
        self.state = State::Unmapped;
        let mut at = 0u64;
        for (target, bytes) in parts {
            let size = bytes.len() as u64;
            if size > 0 {
                encoder.copy_buffer_to_buffer(&self.buffer, at, target, 0, Some(size));
            }
            at += size;
        }
        Ok(Fill {
            bytes: total,
            waited,
        })
    }
}
