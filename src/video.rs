//! The only code that opens or writes a video: [`FrameSource`] and [`FrameSink`],
//! over OpenCV's `VideoCapture` and `VideoWriter` (FFmpeg underneath).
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
        let name = path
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
            .map_err(|e| write_error(e.to_string()))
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
        })
    }

    /// Flushes and closes the file.
    pub fn finish(mut self) -> Result<()> {
        self.writer.release().map_err(|e| Error::Write {
            path: self.path.clone(),
            message: e.to_string(),
        })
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
        let name = path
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
