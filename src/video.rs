//! The only code that opens or writes a video: [`FrameSource`] and [`FrameSink`],
//! over OpenCV's `VideoCapture` and `VideoWriter` (FFmpeg underneath), and
//! [`EncoderPipe`], which writes the overlay through an `ffmpeg` process.
//!
//! Frames cross this boundary as plain BGR bytes ([`Frame`]), so the rest of the
//! library needs no OpenCV types.

use std::path::{Path, PathBuf};

use opencv::core::{
    Mat, MatTraitConst, MatTraitConstManual, MatTraitManual, Scalar, Size, CV_8UC3,
};
use opencv::prelude::{
    VideoCaptureTrait, VideoCaptureTraitConst, VideoWriterTrait, VideoWriterTraitConst,
};
use opencv::videoio;

use crate::error::{Error, Result};

/// One frame: BGR bytes, row-major, 3 per pixel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height × 3` bytes, B, G, R.
    pub bgr: Vec<u8>,
}

/// Video codecs the sink writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
pub enum Codec {
    /// H.264 (libx264) in `.mp4`.
    Avc1,
    /// MPEG-4 part 2 in `.mp4`.
    Mp4v,
    /// Lossless FFV1 in `.mkv`: exact pixels.
    Ffv1,
}

impl Codec {
    /// The file extension for this codec's container.
    pub fn extension(self) -> &'static str {
        match self {
            Codec::Avc1 | Codec::Mp4v => "mp4",
            Codec::Ffv1 => "mkv",
        }
    }

    fn fourcc(self) -> Result<i32> {
        let (a, b, c, d) = match self {
            Codec::Avc1 => ('a', 'v', 'c', '1'),
            Codec::Mp4v => ('m', 'p', '4', 'v'),
            Codec::Ffv1 => ('F', 'F', 'V', '1'),
        };
        videoio::VideoWriter::fourcc(a, b, c, d).map_err(|e| Error::Model(format!("fourcc: {e}")))
    }
}

/// Writes frames into a video file.
pub struct FrameSink {
    writer: videoio::VideoWriter,
    path: PathBuf,
    size: (u32, u32),
    mat: Mat,
    frames: u64,
}

impl FrameSink {
    /// Opens `path` for writing `width × height` frames at `fps`.
    pub fn create(
        path: &Path,
        codec: Codec,
        fps: f64,
        width: u32,
        height: u32,
    ) -> Result<FrameSink> {
        let write_error = |message: String| Error::Write {
            path: path.to_path_buf(),
            message,
        };
        let plain = plain_path(path);
        let name = plain
            .to_str()
            .ok_or_else(|| write_error("the path is not valid UTF-8".into()))?;
        let size = Size::new(width as i32, height as i32);
        let writer = videoio::VideoWriter::new(name, codec.fourcc()?, fps, size, true)
            .map_err(|e| write_error(e.to_string()))?;
        if !writer.is_opened().map_err(|e| write_error(e.to_string()))? {
            return Err(write_error(format!(
                "OpenCV cannot open a {codec:?} video writer here"
            )));
        }
        let mat =
            Mat::new_rows_cols_with_default(height as i32, width as i32, CV_8UC3, Scalar::all(0.0))
                .map_err(|e| write_error(e.to_string()))?;
        Ok(FrameSink {
            writer,
            path: path.to_path_buf(),
            size: (width, height),
            mat,
            frames: 0,
        })
    }

    /// Appends one frame.
    pub fn write(&mut self, frame: &Frame) -> Result<()> {
        let write_error = |message: String| Error::Write {
            path: self.path.clone(),
            message,
        };
        if (frame.width, frame.height) != self.size
            || frame.bgr.len() != (frame.width * frame.height * 3) as usize
        {
            return Err(write_error("frame size differs from the video's".into()));
        }
        self.mat
            .data_bytes_mut()
            .map_err(|e| write_error(e.to_string()))?
            .copy_from_slice(&frame.bgr);
        self.writer
            .write(&self.mat)
            .map_err(|e| write_error(e.to_string()))?;
        self.frames += 1;
        Ok(())
    }

    /// Appends one OpenCV BGR image of the video's size.
    pub fn write_mat(&mut self, mat: &Mat) -> Result<()> {
        if (mat.cols() as u32, mat.rows() as u32) != self.size || mat.typ() != CV_8UC3 {
            return Err(Error::Write {
                path: self.path.clone(),
                message: "image size or type differs from the video's".into(),
            });
        }
        self.writer.write(mat).map_err(|e| Error::Write {
            path: self.path.clone(),
            message: e.to_string(),
        })?;
        self.frames += 1;
        Ok(())
    }

    /// Closes the file without reading it back (it is to be removed).
    pub fn close(mut self) {
        let _ = self.writer.release();
    }

    /// Flushes and closes the file, then reads it back ([`check_written`]: OpenCV's
    /// writer reports no failed write, a full disk included).
    pub fn finish(mut self) -> Result<()> {
        self.writer.release().map_err(|e| Error::Write {
            path: self.path.clone(),
            message: e.to_string(),
        })?;
        check_written(&self.path, self.frames)
    }
}

/// Reads back a video just written with `frames` frames: it must open, and hold
/// them all, as an MP4's index counts them (other containers give OpenCV only a
/// duration, whose frame count may be one off). Neither OpenCV's writer nor FFmpeg
/// 5.1 (which exits 0 when it cannot write the file's end) can be trusted to report
/// a file it did not write whole.
pub fn check_written(path: &Path, frames: u64) -> Result<()> {
    let error = |message: String| Error::Write {
        path: path.to_path_buf(),
        message,
    };
    let held = FrameSource::open(path)
        .map_err(|_| error("the video written does not open as one (is the disk full?)".into()))?
        .frame_count();
    let mp4 = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mp4"));
    if held == frames || (!mp4 && held.abs_diff(frames) <= 1 && held > 0) {
        Ok(())
    } else {
        Err(error(format!(
            "the video written holds {held} of its {frames} frames (is the disk full?)"
        )))
    }
}

/// `path` as it is handed to FFmpeg, by OpenCV or on the `ffmpeg` command line: a
/// relative path starts `./`, so that a first part holding a colon
/// (`run:1/video.mp4`) is not read as a protocol's name ("Protocol not found").
fn plain_path(path: &Path) -> PathBuf {
    if path.is_relative() {
        Path::new(".").join(path)
    } else {
        path.to_path_buf()
    }
}

/// What [`EncoderPipe::create`] has its program encode first, to know that it can
/// (one 64 × 64 frame through libx264, about 0.2 s of `ffmpeg`'s start-up).
pub const ENCODER_PROBE: [&str; 14] = [
    "-v",
    "error",
    "-nostdin",
    "-f",
    "lavfi",
    "-i",
    "color=s=64x64:d=0.04",
    "-c:v",
    "libx264",
    "-preset",
    "veryfast",
    "-f",
    "null",
    "-",
];

/// Writes BGR frames into an H.264 `.mp4` through an `ffmpeg` child process (frames
/// on its standard input), with x264's `veryfast` preset at `-crf 23`. OpenCV's
/// writer offers no preset: its x264 runs at `medium` (`ffmpeg -c:v libx264 -crf 23`
/// on the sidewinding sample alone: 5.1 s of CPU for its 180 720p frames, about
/// 28 ms a frame, at `medium`; 2.1 s at `veryfast`, whose file is a third smaller at
/// the same CRF, its picture a little softer: an overlay is for looking at). The encoder
/// runs in a process group of its own, so a Ctrl-C at the terminal reaches only this
/// process, which then stops it ([`EncoderPipe::abandon`]).
pub struct EncoderPipe {
    child: std::process::Child,
    stdin: Option<std::process::ChildStdin>,
    stderr: Option<std::thread::JoinHandle<String>>,
    path: PathBuf,
    size: (u32, u32),
    frames: u64,
}

impl EncoderPipe {
    /// Starts `program` (`ffmpeg`) writing `width × height` frames at `fps` into
    /// `path`; `Ok(None)` where it cannot (the caller then writes another way):
    /// `program` is not there to run, or it fails [`ENCODER_PROBE`] (an `ffmpeg`
    /// built without libx264 reads a frame or more before it says so, too late to
    /// write the video another way).
    pub fn create(
        program: &str,
        path: &Path,
        fps: f64,
        width: u32,
        height: u32,
    ) -> Result<Option<EncoderPipe>> {
        use std::os::unix::process::CommandExt;
        use std::process::{Command, Stdio};
        let write_error = |message: String| Error::Write {
            path: path.to_path_buf(),
            message,
        };
        if width == 0 || height == 0 || !(fps.is_finite() && fps > 0.0) {
            return Err(write_error(format!(
                "cannot write {width}×{height} frames at {fps} fps"
            )));
        }
        let probed = Command::new(program)
            .args(ENCODER_PROBE)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status();
        if !probed.is_ok_and(|s| s.success()) {
            return Ok(None);
        }
        // 4:2:0 needs an even size: an odd last column or row is padded (black).
        let pad = format!("pad={}:{}", width.div_ceil(2) * 2, height.div_ceil(2) * 2);
        let spawned = Command::new(program)
            .args(["-v", "error", "-y", "-f", "rawvideo", "-pix_fmt", "bgr24"])
            .args(["-video_size", &format!("{width}x{height}")])
            .args(["-framerate", &format!("{fps}"), "-i", "pipe:0", "-an"])
            .args(["-vf", &pad, "-c:v", "libx264", "-preset", "veryfast"])
            .args([
                "-crf",
                "23",
                "-pix_fmt",
                "yuv420p",
                "-movflags",
                "+faststart",
            ])
            .args(["-f", "mp4"])
            .arg(plain_path(path))
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .process_group(0)
            .spawn();
        let Ok(mut child) = spawned else {
            return Ok(None);
        };
        let stdin = child.stdin.take();
        // Its standard error, read to the end as it comes (it cannot fill and stall).
        let stderr = match child.stderr.take() {
            Some(mut err) => {
                let reader = std::thread::Builder::new()
                    .name("encoder-stderr".into())
                    .spawn(move || {
                        let mut bytes = Vec::new();
                        let _ = std::io::Read::read_to_end(&mut err, &mut bytes);
                        String::from_utf8_lossy(&bytes).into_owned()
                    });
                match reader {
                    Ok(handle) => Some(handle),
                    Err(_) => {
                        let _ = child.kill();
                        let _ = child.wait();
                        return Ok(None);
                    }
                }
            }
            None => None,
        };
        Ok(Some(EncoderPipe {
            child,
            stdin,
            stderr,
            path: path.to_path_buf(),
            size: (width, height),
            frames: 0,
        }))
    }

    /// Appends one frame of the video's size (BGR bytes, row-major).
    pub fn write_bgr(&mut self, width: u32, height: u32, bgr: &[u8]) -> Result<()> {
        if (width, height) != self.size || bgr.len() != width as usize * height as usize * 3 {
            return Err(self.error("frame size differs from the video's".into()));
        }
        let written = match self.stdin.as_mut() {
            Some(stdin) => std::io::Write::write_all(stdin, bgr),
            None => Err(std::io::ErrorKind::BrokenPipe.into()),
        };
        written.map_err(|e| {
            // The encoder stopped: its own words say why.
            self.stdin = None;
            let _ = self.child.wait();
            let said = self.said();
            self.error(format!("the encoder stopped ({e}){said}"))
        })?;
        self.frames += 1;
        Ok(())
    }

    /// Appends one OpenCV BGR image of the video's size.
    pub fn write_mat(&mut self, mat: &Mat) -> Result<()> {
        if mat.typ() != CV_8UC3 {
            return Err(self.error("image type differs from the video's".into()));
        }
        if !mat.is_continuous() {
            return Err(self.error("image rows are not contiguous".into()));
        }
        let bytes = mat.data_bytes().map_err(|e| self.error(e.to_string()))?;
        self.write_bgr(mat.cols() as u32, mat.rows() as u32, bytes)
    }

    /// Flushes and closes the file: the encoder's end of input, then its exit.
    pub fn finish(mut self) -> Result<()> {
        self.stdin = None;
        let status = self.child.wait();
        let said = self.said();
        match status {
            // At `-v error` it writes nothing on a good run. FFmpeg 5.1 exits 0 when
            // it cannot write the file's end ("Error writing trailer of …: No space
            // left on device"): its words, not its status, say the file is torn.
            Ok(s) if s.success() && said.is_empty() => check_written(&self.path, self.frames),
            Ok(s) if s.success() => Err(self.error(format!("the encoder reported an error{said}"))),
            Ok(s) => Err(self.error(format!("the encoder failed ({s}){said}"))),
            Err(e) => Err(self.error(format!("the encoder was lost ({e})"))),
        }
    }

    /// Stops the encoder at once; the unfinished file is the caller's to remove.
    pub fn abandon(mut self) {
        self.stop();
    }

    fn stop(&mut self) {
        self.stdin = None;
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = self.said();
    }

    /// The last lines the encoder wrote to its standard error (up to three: the
    /// cause often comes just before the last), as `: …; …`, or nothing.
    fn said(&mut self) -> String {
        let text = self
            .stderr
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default();
        let mut last: Vec<&str> = text
            .lines()
            .map(str::trim)
            // FFmpeg's "Last message repeated N times" says nothing of the cause.
            .filter(|l| !l.is_empty() && !l.starts_with("Last message repeated"))
            .rev()
            .take(3)
            .collect();
        last.reverse();
        if last.is_empty() {
            String::new()
        } else {
            format!(": {}", last.join("; "))
        }
    }

    fn error(&self, message: String) -> Error {
        Error::Write {
            path: self.path.clone(),
            message,
        }
    }
}

impl Drop for EncoderPipe {
    /// An encoder neither finished nor abandoned (an early return) is stopped, so that
    /// it does not outlive its writer.
    fn drop(&mut self) {
        if self.stdin.is_some() || self.stderr.is_some() {
            self.stop();
        }
    }
}

/// Reads frames from a video file, one at a time (memory does not grow with length).
pub struct FrameSource {
    capture: videoio::VideoCapture,
    path: PathBuf,
    mat: Mat,
}

impl FrameSource {
    /// Opens a video that FFmpeg can read.
    pub fn open(path: &Path) -> Result<FrameSource> {
        let video_error = |message: String| Error::Video {
            path: path.to_path_buf(),
            message,
        };
        if !path.is_file() {
            return Err(Error::Read {
                path: path.to_path_buf(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
            });
        }
        if std::fs::metadata(path).map(|m| m.len()).unwrap_or(1) == 0 {
            return Err(video_error(
                "is empty (0 bytes); was the recording copied whole?".into(),
            ));
        }
        let plain = plain_path(path);
        let name = plain
            .to_str()
            .ok_or_else(|| video_error("the path is not valid UTF-8".into()))?;
        let capture = videoio::VideoCapture::from_file(name, videoio::CAP_FFMPEG)
            .map_err(|e| video_error(e.to_string()))?;
        if !capture
            .is_opened()
            .map_err(|e| video_error(e.to_string()))?
        {
            return Err(video_error(
                "cannot be opened as a video: not a format FFmpeg reads, or damaged (an MP4 cut short loses its index and cannot be read at all; `ffprobe` on it tells more)".into(),
            ));
        }
        Ok(FrameSource {
            capture,
            path: path.to_path_buf(),
            mat: Mat::default(),
        })
    }

    /// Frame rate from the container.
    pub fn fps(&self) -> f64 {
        self.capture.get(videoio::CAP_PROP_FPS).unwrap_or(0.0)
    }

    /// Frame count from the container (may be an estimate).
    pub fn frame_count(&self) -> u64 {
        self.capture
            .get(videoio::CAP_PROP_FRAME_COUNT)
            .unwrap_or(0.0)
            .max(0.0) as u64
    }

    /// The next frame, or `None` at the end.
    pub fn next_frame(&mut self) -> Result<Option<Frame>> {
        let ok = self.capture.read(&mut self.mat).map_err(|e| Error::Video {
            path: self.path.clone(),
            message: format!("cannot decode a frame: {e}"),
        })?;
        if !ok || self.mat.empty() {
            return Ok(None);
        }
        let (width, height) = (self.mat.cols() as u32, self.mat.rows() as u32);
        // Decoded frames are continuous; `data_bytes` refuses anything else.
        let bytes = self.mat.data_bytes().map_err(|e| Error::Video {
            path: self.path.clone(),
            message: format!("unexpected frame layout: {e}"),
        })?;
        if bytes.len() != (width * height * 3) as usize {
            return Err(Error::Video {
                path: self.path.clone(),
                message: "frames are not 8-bit BGR".into(),
            });
        }
        Ok(Some(Frame {
            width,
            height,
            bgr: bytes.to_vec(),
        }))
    }
}

/// File extensions read as still images rather than videos.
pub const IMAGE_EXTENSIONS: [&str; 7] = ["png", "jpg", "jpeg", "bmp", "tif", "tiff", "webp"];

/// Whether `path` names a still image (by its extension).
pub fn is_image_path(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

/// Reads a still image as a BGR frame.
pub fn read_image(path: &Path) -> Result<Frame> {
    if !path.is_file() {
        return Err(Error::Read {
            path: path.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
        });
    }
    let bad = |message: String| Error::Video {
        path: path.to_path_buf(),
        message,
    };
    let name = path
        .to_str()
        .ok_or_else(|| bad("the path is not valid UTF-8".into()))?;
    let mat = opencv::imgcodecs::imread(name, opencv::imgcodecs::IMREAD_COLOR)
        .map_err(|e| bad(e.to_string()))?;
    if mat.empty() {
        return Err(bad(
            "cannot be read as an image; is it a PNG or JPEG file?".into()
        ));
    }
    let (width, height) = (mat.cols() as u32, mat.rows() as u32);
    let bytes = mat.data_bytes().map_err(|e| bad(e.to_string()))?;
    Ok(Frame {
        width,
        height,
        bgr: bytes.to_vec(),
    })
}

/// Frame `index` of a video, or the image itself.
pub fn read_frame(path: &Path, index: u64) -> Result<Frame> {
    if is_image_path(path) {
        return read_image(path);
    }
    let mut source = FrameSource::open(path)?;
    let mut k = 0;
    while let Some(frame) = source.next_frame()? {
        if k == index {
            return Ok(frame);
        }
        k += 1;
    }
    Err(Error::Video {
        path: path.to_path_buf(),
        message: if k == 0 {
            "has no frames that can be decoded; is it a video file FFmpeg reads?".into()
        } else {
            format!("has {k} frames, so there is no frame {index} ([camera] frame)")
        },
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A frame whose colour steps in 8-pixel squares (kept by H.264 within a few
    /// levels), its shade moving with `k`.
    fn squares(width: u32, height: u32, k: u32) -> Vec<u8> {
        let mut bgr = Vec::with_capacity((width * height * 3) as usize);
        for v in 0..height {
            for u in 0..width {
                let cell = (u / 8 + v / 8 + k) % 4;
                bgr.extend_from_slice(&[(cell * 60) as u8, 128, (255 - cell * 60) as u8]);
            }
        }
        bgr
    }

    #[test]
    fn the_encoder_pipe_writes_every_frame_and_pads_an_odd_size() -> Result<()> {
        let dir = tempfile::tempdir().map_err(|e| Error::Model(e.to_string()))?;
        for (width, height) in [(64, 48), (63, 47)] {
            // A colon in the name: a file, not a protocol.
            let path = dir.path().join(format!("{width}:{height}.mp4"));
            let mut pipe = EncoderPipe::create("ffmpeg", &path, 25.0, width, height)?
                .ok_or_else(|| Error::Model("ffmpeg is not installed".into()))?;
            for k in 0..10 {
                pipe.write_bgr(width, height, &squares(width, height, k))?;
            }
            assert!(pipe.write_bgr(width + 1, height, &[0; 3]).is_err());
            pipe.finish()?;
            let mut source = FrameSource::open(&path)?;
            let mut k = 0;
            while let Some(frame) = source.next_frame()? {
                // The even size 4:2:0 needs; the picture in its top left.
                assert_eq!(
                    (frame.width, frame.height),
                    (width.div_ceil(2) * 2, height.div_ceil(2) * 2)
                );
                let want = squares(width, height, k);
                let (mut worst, mut sum, mut count) = (0i32, 0i32, 0i32);
                for v in 0..height {
                    for u in 0..width {
                        let a = ((v * frame.width + u) * 3) as usize;
                        let b = ((v * width + u) * 3) as usize;
                        for c in 0..3 {
                            let d = i32::from(frame.bgr[a + c]) - i32::from(want[b + c]);
                            // Away from the squares' edges, which 4:2:0 blurs.
                            if u % 8 > 1 && u % 8 < 6 && v % 8 > 1 && v % 8 < 6 {
                                worst = worst.max(d.abs());
                                sum += d.abs();
                                count += 1;
                            }
                        }
                    }
                }
                // A picture moved or scaled by a pixel would be off by the squares'
                // steps of 60 levels.
                let mean = sum as f64 / count as f64;
                assert!(
                    worst < 45 && mean < 6.0,
                    "{width}x{height} frame {k}: off by {worst} at worst, {mean:.1} on average"
                );
                k += 1;
            }
            assert_eq!(k, 10, "{width}x{height}: every frame");
        }
        Ok(())
    }

    /// An executable shell script `name` in `dir` with `body`.
    pub(crate) fn script(dir: &Path, name: &str, body: &str) -> std::io::Result<PathBuf> {
        use std::os::unix::fs::PermissionsExt;
        let path = dir.join(name);
        std::fs::write(&path, format!("#!/bin/sh\n{body}\n"))?;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755))?;
        Ok(path)
    }

    #[test]
    fn an_encoder_that_is_not_there_or_fails_is_said() -> Result<()> {
        let dir = tempfile::tempdir().map_err(|e| Error::Model(e.to_string()))?;
        let path = dir.path().join("out.mp4");
        let io = |e: std::io::Error| Error::Model(e.to_string());
        // Not there, or failing the probe (as an ffmpeg without libx264 does, after
        // reading what it is given): no pipe, the caller writes another way.
        let without_x264 = script(
            dir.path(),
            "no-x264",
            "head -c 3000000 >/dev/null; echo \"Unknown encoder 'libx264'\" >&2; exit 1",
        )
        .map_err(io)?;
        for program in [
            "srs-track-no-such-encoder",
            "false",
            &without_x264.to_string_lossy(),
        ] {
            assert!(
                EncoderPipe::create(program, &path, 25.0, 8, 8)?.is_none(),
                "{program}"
            );
        }
        // One that passes the probe and stops after 100 kB: a write or the finish
        // fails, naming the file and in the encoder's words.
        let full = script(
            dir.path(),
            "disk-full",
            "case \"$*\" in *lavfi*) exit 0;; esac\nhead -c 100000 >/dev/null\necho 'av_interleaved_write_frame(): No space left on device' >&2\necho 'Conversion failed!' >&2\nexit 1",
        )
        .map_err(io)?;
        let mut pipe = EncoderPipe::create(&full.to_string_lossy(), &path, 25.0, 64, 48)?
            .ok_or_else(|| Error::Model("the probe was not passed".into()))?;
        let written = (0..40).try_for_each(|k| pipe.write_bgr(64, 48, &squares(64, 48, k)));
        let result = written.and_then(|()| pipe.finish());
        let error = result
            .err()
            .ok_or_else(|| Error::Model("no error".into()))?;
        let text = error.to_string();
        assert!(
            text.contains("out.mp4") && text.contains("No space left on device"),
            "{text}"
        );
        Ok(())
    }
}
