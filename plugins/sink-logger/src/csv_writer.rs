//! The CSV side of the logger, off the control loop: the loop hands each
//! step's messages (their encoded bytes, in buffers reused from step to
//! step) to a thread that formats the rows and owns the files. The loop
//! copies bytes; the numbers are formatted here.
//!
//! Like the MCAP writer, it polls every millisecond (the loop never wakes
//! a thread) and holds a bounded queue: when it is full the loop drops the
//! message (counted) on the wall clock and waits on the simulated clock.
//! A write failure ends the thread with its reason, which the loop reads
//! through [`CsvSink::stopped`] and [`CsvSink::close`].

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::csv::{Line, csv};

/// The files are flushed when this much wall time has passed since the
/// last flush: a killed run loses at most about the last 50 ms of them.
const FLUSH_EVERY: Duration = Duration::from_millis(50);

/// Each file's buffer: a write system call per 64 KiB.
const BUFFER: usize = 64 * 1024;

/// How long the thread sleeps when there is nothing to write.
const POLL: Duration = Duration::from_millis(1);

/// The most spare buffers kept.
const POOL: usize = 4096;

/// What the loop and the thread share.
#[derive(Debug, Default)]
struct Shared {
    /// `(input port, encoded message)`, in the loop's order.
    queue: Mutex<Vec<(u32, Vec<u8>)>>,
    /// Buffers handed back for reuse.
    free: Mutex<Vec<Vec<u8>>>,
    closed: AtomicBool,
    /// Messages queued and not yet written.
    in_flight: AtomicU64,
    /// Bytes written to the files so far.
    bytes: AtomicU64,
    /// Metrics values left out of a file (a name not among its columns).
    extra: AtomicU64,
}

/// One port's file.
#[derive(Debug)]
struct Port {
    file: BufWriter<File>,
    header: bool,
}

/// The thread's side: the files and the lines being built.
#[derive(Debug)]
struct Files {
    dir: PathBuf,
    keys: BTreeMap<u32, String>,
    files: BTreeMap<u32, Port>,
    /// Per Metrics port: the file's columns (the first message's names).
    columns: BTreeMap<u32, Vec<String>>,
    header: Line,
    row: Line,
    extra: u64,
}

impl Files {
    /// The row of one message (and the file's header before its first).
    fn write(&mut self, port: u32, bytes: &[u8], shared: &Shared) -> Result<(), String> {
        let key = self.keys.get(&port).map_or("?", String::as_str);
        let needs_header = !self.files.get(&port).is_some_and(|p| p.header);
        let header = needs_header.then_some(&mut self.header);
        let columns = self.columns.entry(port).or_default();
        let before = self.extra;
        csv(bytes, header, &mut self.row, columns, &mut self.extra)
            .map_err(|e| format!("{key}: {e}"))?;
        if self.extra != before {
            shared.extra.store(self.extra, Ordering::Relaxed);
        }
        let p = match self.files.get_mut(&port) {
            Some(p) => p,
            None => {
                // trocar/<ws>/<instance>/<port> → <instance>.<port>.csv
                let name = key.splitn(3, '/').nth(2).unwrap_or(key).replace('/', ".");
                let path = self.dir.join(format!("{name}.csv"));
                let file = File::create(&path)
                    .map_err(|e| format!("cannot create {}: {e}", path.display()))?;
                self.files.entry(port).or_insert(Port {
                    file: BufWriter::with_capacity(BUFFER, file),
                    header: false,
                })
            }
        };
        let mut n = 0;
        if !p.header {
            p.file
                .write_all(self.header.buf.as_bytes())
                .map_err(|e| format!("{key}: {e}"))?;
            n += self.header.buf.len();
            p.header = true;
        }
        p.file
            .write_all(self.row.buf.as_bytes())
            .map_err(|e| format!("{key}: {e}"))?;
        n += self.row.buf.len();
        shared.bytes.fetch_add(n as u64, Ordering::Relaxed);
        Ok(())
    }

    fn flush(&mut self) -> Result<(), String> {
        self.files
            .values_mut()
            .try_for_each(|p| p.file.flush())
            .map_err(|e| e.to_string())
    }
}

/// A writer thread's next batch: what the loop queued, swapped into
/// `batch` (empty when nothing was). Both writer threads take theirs so.
///
/// # Errors
/// A poisoned lock (the loop panicked while holding it).
pub(crate) fn take_batch<T>(
    queue: &Mutex<Vec<T>>,
    batch: &mut Vec<T>,
    what: &str,
) -> Result<(), String> {
    let mut q = queue
        .lock()
        .map_err(|_| format!("the {what} queue's lock is poisoned"))?;
    std::mem::swap(&mut *q, batch);
    Ok(())
}

/// Whether a writer thread is done: closed and nothing left (the loop
/// hands over its last batch before it sets `closed`).
pub(crate) fn drained<T>(closed: &AtomicBool, queue: &Mutex<Vec<T>>) -> bool {
    closed.load(Ordering::Acquire) && queue.lock().is_ok_and(|q| q.is_empty())
}

fn write_loop(mut files: Files, shared: &Shared) -> Result<(), String> {
    let mut batch = Vec::new();
    let mut flushed_at = Instant::now();
    loop {
        take_batch(&shared.queue, &mut batch, "CSV")?;
        if batch.is_empty() {
            if drained(&shared.closed, &shared.queue) {
                break;
            }
            std::thread::sleep(POLL);
            continue;
        }
        shared
            .in_flight
            .fetch_sub(batch.len() as u64, Ordering::Relaxed);
        let mut spent = Vec::with_capacity(batch.len());
        let mut result = Ok(());
        for (port, bytes) in batch.drain(..) {
            if result.is_ok() {
                result = files.write(port, &bytes, shared);
            }
            spent.push(bytes);
        }
        if let Ok(mut free) = shared.free.lock() {
            let room = POOL.saturating_sub(free.len());
            free.extend(spent.into_iter().take(room));
        }
        result?;
        if flushed_at.elapsed() >= FLUSH_EVERY {
            files.flush()?;
            flushed_at = Instant::now();
        }
    }
    files.flush()
}

/// The loop's side of the CSV writer.
#[derive(Debug)]
pub(crate) struct CsvSink {
    shared: Arc<Shared>,
    batch: Vec<(u32, Vec<u8>)>,
    spare: Vec<Vec<u8>>,
    capacity: usize,
    thread: Option<JoinHandle<Result<(), String>>>,
    /// Wait for the thread instead of dropping (the simulated clock).
    pub(crate) wait_when_full: bool,
    /// Messages dropped because the queue was full.
    pub(crate) dropped: u64,
}

impl CsvSink {
    /// Starts the thread writing into `dir`, one file per input of `keys`
    /// (input port → its key), created at the port's first message.
    ///
    /// # Errors
    /// When the thread cannot be started.
    pub(crate) fn start(
        dir: PathBuf,
        keys: BTreeMap<u32, String>,
        capacity: usize,
    ) -> Result<Self, String> {
        let shared = Arc::new(Shared::default());
        let files = Files {
            dir,
            keys,
            files: BTreeMap::new(),
            columns: BTreeMap::new(),
            header: Line::default(),
            row: Line::default(),
            extra: 0,
        };
        let s2 = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("trocar-csv".into())
            .spawn(move || write_loop(files, &s2))
            .map_err(|e| format!("cannot start the CSV writer: {e}"))?;
        Ok(Self {
            shared,
            batch: Vec::new(),
            spare: Vec::new(),
            capacity: capacity.max(1),
            thread: Some(thread),
            wait_when_full: false,
            dropped: 0,
        })
    }

    fn behind(&self) -> usize {
        usize::try_from(self.shared.in_flight.load(Ordering::Relaxed)).unwrap_or(usize::MAX)
            + self.batch.len()
    }

    /// Queues one message of input `port` (its bytes copied into a reused
    /// buffer); dropped and counted when the thread is `capacity` behind,
    /// unless [`CsvSink::wait_when_full`].
    pub(crate) fn send(&mut self, port: u32, bytes: &[u8]) {
        if self.behind() >= self.capacity {
            if !self.wait_when_full {
                self.dropped += 1;
                return;
            }
            self.flush();
            while self.behind() >= self.capacity && !self.stopped() {
                std::thread::sleep(POLL);
            }
        }
        if self.spare.is_empty()
            && let Ok(mut free) = self.shared.free.lock()
        {
            std::mem::swap(&mut self.spare, &mut *free);
        }
        let mut b = self.spare.pop().unwrap_or_default();
        b.clear();
        b.extend_from_slice(bytes);
        self.batch.push((port, b));
    }

    /// Hands the step's messages to the thread.
    pub(crate) fn flush(&mut self) {
        if self.batch.is_empty() {
            return;
        }
        let n = self.batch.len() as u64;
        match self.shared.queue.lock() {
            Ok(mut q) => {
                self.shared.in_flight.fetch_add(n, Ordering::Relaxed);
                q.append(&mut self.batch);
            }
            Err(_) => {
                self.dropped += n;
                self.batch.clear();
            }
        }
    }

    /// Waits until the thread has written everything queued (or stopped).
    pub(crate) fn sync(&mut self) {
        self.flush();
        while self.shared.in_flight.load(Ordering::Relaxed) > 0 && !self.stopped() {
            std::thread::sleep(POLL);
        }
    }

    /// Bytes written to the files so far.
    pub(crate) fn bytes(&self) -> u64 {
        self.shared.bytes.load(Ordering::Relaxed)
    }

    /// Metrics values left out of the files so far.
    pub(crate) fn left_out(&self) -> u64 {
        self.shared.extra.load(Ordering::Relaxed)
    }

    /// Whether the thread has stopped before being closed (a write
    /// failed); [`CsvSink::close`] says why.
    pub(crate) fn stopped(&self) -> bool {
        self.thread
            .as_ref()
            .is_some_and(std::thread::JoinHandle::is_finished)
    }

    /// Hands over what is left, waits for the thread and flushes the files.
    ///
    /// # Errors
    /// The thread's reason for stopping, if it failed.
    pub(crate) fn close(&mut self) -> Result<(), String> {
        self.flush();
        self.shared.closed.store(true, Ordering::Release);
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| "the CSV writer thread panicked".to_string())?,
            None => Ok(()),
        }
    }
}
