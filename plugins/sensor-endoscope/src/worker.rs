//! The render thread: one frame at a time, handed over through a slot, so
//! that the control loop never waits for a frame on the wall clock (a
//! frame due while the thread is busy is dropped, and counted).

use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;

use trocar_dq::UnitDualQuaternion;
use trocar_plugin_api::msg::{Image, ImageEncoding};
use trocar_scene::abdomen::Abdomen;
use trocar_scene::camera::Intrinsics;
use trocar_scene::render::{Frame, Solid, Texture, render_with};

/// One frame to render.
#[derive(Debug)]
pub(crate) struct Job {
    /// The pose's time, ns.
    pub time_ns: u64,
    /// The camera's pose in the room.
    pub camera: UnitDualQuaternion,
    /// Everything in view, in the room.
    pub solids: Vec<Solid>,
}

/// What the loop and the thread share.
#[derive(Debug, Default)]
struct Slots {
    job: Option<Job>,
    done: Option<Result<(Image, f64), String>>,
    busy: bool,
    stop: bool,
}

#[derive(Debug, Default)]
struct Shared {
    slots: Mutex<Slots>,
    wake: Condvar,
}

/// The image's storage.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Format {
    /// Raw RGB8.
    Rgb8,
    /// JPEG of this quality (1–100).
    Jpeg(u8),
}

/// The thread and its hand-over slots.
#[derive(Debug)]
pub(crate) struct Worker {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl Worker {
    /// Starts the thread, which first paints the abdomen's texture for
    /// the trocar at `scene.1`.
    pub(crate) fn start(
        k: Intrinsics,
        scene: (Abdomen, UnitDualQuaternion),
        format: Format,
        frame_id: String,
        threads: usize,
    ) -> Result<Self, String> {
        let shared = Arc::new(Shared::default());
        let s2 = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("trocar-endoscope".into())
            .spawn(move || {
                let texture = scene.0.texture(&scene.1);
                run(&s2, &k, &texture, format, &frame_id, threads);
            })
            .map_err(|e| format!("cannot start the render thread: {e}"))?;
        Ok(Self {
            shared,
            thread: Some(thread),
        })
    }

    /// Hands `job` over if the thread is free; `false` (nothing done) when
    /// it is still busy with the previous frame.
    pub(crate) fn submit(&self, job: Job) -> bool {
        let Ok(mut s) = self.shared.slots.lock() else {
            return false;
        };
        if s.busy || s.job.is_some() {
            return false;
        }
        s.job = Some(job);
        s.busy = true;
        self.shared.wake.notify_all();
        true
    }

    /// The finished frame, if any, with its render time (ms); `wait`: wait
    /// for the frame in hand (the simulated clock: nothing real waits).
    pub(crate) fn take(&self, wait: bool) -> Option<Result<(Image, f64), String>> {
        let mut s = self.shared.slots.lock().ok()?;
        while wait && s.busy && s.done.is_none() {
            s = self.shared.wake.wait(s).ok()?;
        }
        s.done.take()
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        if let Ok(mut s) = self.shared.slots.lock() {
            s.stop = true;
            self.shared.wake.notify_all();
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn run(
    shared: &Shared,
    k: &Intrinsics,
    texture: &Texture,
    format: Format,
    frame_id: &str,
    threads: usize,
) {
    let mut frame = Frame::default();
    loop {
        let job = {
            let Ok(mut s) = shared.slots.lock() else {
                return;
            };
            loop {
                if s.stop {
                    return;
                }
                if let Some(j) = s.job.take() {
                    break j;
                }
                let Ok(next) = shared.wake.wait(s) else {
                    return;
                };
                s = next;
            }
        };
        let t0 = std::time::Instant::now();
        render_with(
            &job.solids,
            Some(texture),
            &job.camera,
            k,
            &mut frame,
            threads,
        );
        let image = encode(&frame, k, format, frame_id, job.time_ns);
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        let Ok(mut s) = shared.slots.lock() else {
            return;
        };
        s.done = Some(image.map(|i| (i, ms)));
        s.busy = false;
        shared.wake.notify_all();
    }
}

fn encode(
    frame: &Frame,
    k: &Intrinsics,
    format: Format,
    frame_id: &str,
    time_ns: u64,
) -> Result<Image, String> {
    let (encoding, data) = match format {
        Format::Rgb8 => (ImageEncoding::Rgb8, frame.rgb.clone()),
        Format::Jpeg(q) => {
            let mut out = Vec::with_capacity(64 * 1024);
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, q)
                .encode(
                    &frame.rgb,
                    frame.width,
                    frame.height,
                    image::ColorType::Rgb8,
                )
                .map_err(|e| format!("JPEG encoding failed: {e}"))?;
            (ImageEncoding::Jpeg, out)
        }
    };
    Ok(Image {
        time_ns,
        frame: frame_id.to_string(),
        encoding,
        width: frame.width,
        height: frame.height,
        fx: k.fx,
        fy: k.fy,
        cx: k.cx,
        cy: k.cy,
        data,
    })
}
