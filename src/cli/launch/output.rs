//! Line-prefixed output of the children: reader tasks per pipe, one writer thread for the terminal and logs.
//!
//! Each child's stdout and stderr are read line by line by a tokio task and sent (bounded channel: a child
//! that floods its output is slowed down, never buffered without limit) to a single writer thread that owns
//! `continuum`'s stdout, stderr and the `--log-dir` files. A line is written with one `write_all`, so lines of
//! different nodes never interleave. A writer that blocks (a full terminal pipe) blocks only this thread, never
//! the supervisor's signal handling.

use std::fs::File;
use std::io::Write;
use std::path::Path;
use std::thread::JoinHandle;

use tokio::io::{AsyncBufReadExt, AsyncRead, BufReader};
use tokio::sync::mpsc;

/// Prefix of the supervisor's own messages.
pub const SUPERVISOR_PREFIX: &str = "[continuum] ";

/// Longest line passed through in one piece, bytes; longer lines are split.
const MAX_LINE: usize = 64 * 1024;

/// Which of a child's pipes a line came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// The child's stdout (written to `continuum`'s stdout).
    Stdout,
    /// The child's stderr (written to `continuum`'s stderr).
    Stderr,
}

enum Msg {
    Line {
        node: usize,
        stream: Stream,
        bytes: Vec<u8>,
    },
    Notice {
        node: Option<usize>,
        text: String,
    },
    Status(Vec<StatusText>),
    Quit,
}

/// How status lines are shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StatusMode {
    /// stdout is a terminal: the block of status lines stays at the bottom, redrawn in place.
    Terminal,
    /// Plain `[status] ...` lines on stdout, one per system per report.
    Plain,
}

impl StatusMode {
    /// `Terminal` when stdout is a terminal (and `TERM` is not `dumb`), else `Plain`.
    pub fn detect() -> Self {
        use std::io::IsTerminal;
        let dumb = std::env::var("TERM").is_ok_and(|t| t == "dumb");
        if std::io::stdout().is_terminal() && !dumb {
            StatusMode::Terminal
        } else {
            StatusMode::Plain
        }
    }
}

/// One status line as the writer shows it: `pretty` in the block redrawn on a terminal, else `plain` after
/// [`STATUS_PREFIX`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StatusText {
    /// The terminal form.
    pub pretty: String,
    /// The plain form.
    pub plain: String,
}

/// Prefix of a plain status line.
pub const STATUS_PREFIX: &str = "[status] ";

/// Handle to send lines and notices to the writer thread.
#[derive(Clone)]
pub struct OutputTx {
    tx: mpsc::Sender<Msg>,
}

impl OutputTx {
    /// A supervisor message (to stderr with the `[continuum] ` prefix, and to the node's log if `node`).
    ///
    /// Never blocks: if the channel is full the message is queued by a task.
    pub fn notice(&self, node: Option<usize>, text: String) {
        match self.tx.try_send(Msg::Notice { node, text }) {
            Ok(()) | Err(mpsc::error::TrySendError::Closed(_)) => {}
            Err(mpsc::error::TrySendError::Full(m)) => {
                let tx = self.tx.clone();
                tokio::spawn(async move {
                    let _ = tx.send(m).await;
                });
            }
        }
    }

    /// A status report (one line per system). Dropped if the writer is busy: the next one follows soon.
    pub fn status(&self, lines: Vec<StatusText>) {
        let _ = self.tx.try_send(Msg::Status(lines));
    }

    /// Read `pipe` to its end, sending each line (without its `\n`, or `\r\n`) as node `node`'s `stream`.
    /// A last line without a newline is sent too.
    pub async fn pump<R: AsyncRead + Unpin>(self, node: usize, stream: Stream, pipe: R) {
        let mut reader = BufReader::new(pipe);
        let mut line = Vec::new();
        // A read error ends the stream like EOF.
        while let Ok(buf) = reader.fill_buf().await {
            if buf.is_empty() {
                break;
            }
            let (used, complete) = match buf.iter().position(|&b| b == b'\n') {
                Some(i) => {
                    line.extend_from_slice(&buf[..i]);
                    (i + 1, true)
                }
                None => {
                    line.extend_from_slice(buf);
                    (buf.len(), line.len() >= MAX_LINE)
                }
            };
            reader.consume(used);
            if complete {
                if line.last() == Some(&b'\r') {
                    line.pop();
                }
                let bytes = std::mem::take(&mut line);
                if self
                    .tx
                    .send(Msg::Line {
                        node,
                        stream,
                        bytes,
                    })
                    .await
                    .is_err()
                {
                    return;
                }
            }
        }
        if !line.is_empty() {
            let _ = self
                .tx
                .send(Msg::Line {
                    node,
                    stream,
                    bytes: line,
                })
                .await;
        }
    }
}

/// The writer thread.
pub struct Output {
    tx: OutputTx,
    thread: JoinHandle<()>,
}

impl Output {
    /// Start the writer thread for nodes `names`; with `log_dir`, open (append) `log_dir/<name>.log` each.
    pub fn start(
        names: Vec<String>,
        log_dir: Option<&Path>,
        status: StatusMode,
    ) -> std::io::Result<Self> {
        let mut logs = Vec::with_capacity(names.len());
        if let Some(dir) = log_dir {
            std::fs::create_dir_all(dir)?;
            let stamp = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            for name in &names {
                let path = dir.join(format!("{name}.log"));
                let mut f = std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(&path)
                    .map_err(|e| {
                        std::io::Error::new(e.kind(), format!("{}: {e}", path.display()))
                    })?;
                writeln!(f, "{SUPERVISOR_PREFIX}launch started (unix time {stamp} s)")?;
                logs.push(Some(f));
            }
        } else {
            logs.resize_with(names.len(), || None);
        }
        let (tx, rx) = mpsc::channel(1024);
        let thread = std::thread::Builder::new()
            .name("continuum-output".into())
            .spawn(move || writer(rx, names, logs, status))?;
        Ok(Self {
            tx: OutputTx { tx },
            thread,
        })
    }

    /// A sender handle.
    pub fn tx(&self) -> OutputTx {
        self.tx.clone()
    }

    /// Write everything queued so far, then stop the thread (pipes still open are abandoned).
    pub async fn finish(self) {
        let _ = self.tx.tx.send(Msg::Quit).await;
        let _ = tokio::task::spawn_blocking(move || self.thread.join()).await;
    }
}

/// The terminal's width in columns, if stdout is a terminal that says.
fn terminal_width() -> Option<usize> {
    // SAFETY: TIOCGWINSZ fills a `winsize`; no other memory is touched.
    unsafe {
        let mut ws: libc::winsize = std::mem::zeroed();
        (libc::ioctl(libc::STDOUT_FILENO, libc::TIOCGWINSZ, &mut ws) == 0 && ws.ws_col > 0)
            .then_some(ws.ws_col as usize)
    }
}

/// The status block at the bottom of a terminal: erased before any other line is written, drawn again after.
struct Block {
    lines: Vec<String>,
    /// Lines currently on screen.
    shown: usize,
    /// Whether stderr is the terminal too (then its lines must not overwrite the block either).
    stderr_tty: bool,
}

impl Block {
    fn erase(&mut self, out: &mut Vec<u8>) {
        if self.shown > 0 {
            // Cursor up to the block's first line, column 0, clear to the end of the screen.
            out.extend_from_slice(format!("\x1b[{}A\r\x1b[J", self.shown).as_bytes());
            self.shown = 0;
        }
    }
    fn draw(&mut self, out: &mut Vec<u8>) {
        let width = terminal_width().unwrap_or(200).max(20);
        for l in &self.lines {
            // Never wrap: a wrapped line would break the cursor arithmetic of the next erase.
            let cut: String = l.chars().take(width - 1).collect();
            out.extend_from_slice(cut.as_bytes());
            out.extend_from_slice(b"\x1b[K\n");
        }
        self.shown = self.lines.len();
    }
}

fn writer(
    mut rx: mpsc::Receiver<Msg>,
    names: Vec<String>,
    mut logs: Vec<Option<File>>,
    status: StatusMode,
) {
    use std::io::IsTerminal;
    let mut buf = Vec::with_capacity(256);
    let mut block = (status == StatusMode::Terminal).then(|| Block {
        lines: Vec::new(),
        shown: 0,
        stderr_tty: std::io::stderr().is_terminal(),
    });
    // Write `line` to `stream`, keeping the terminal's status block below it.
    let emit = |block: &mut Option<Block>, stream: Stream, line: &[u8]| {
        let mut pre = Vec::new();
        let mut post = Vec::new();
        if let Some(b) = block.as_mut() {
            if stream == Stream::Stdout || b.stderr_tty {
                b.erase(&mut pre);
                b.draw(&mut post);
            }
        }
        let mut so = std::io::stdout().lock();
        if !pre.is_empty() {
            let _ = so.write_all(&pre);
            let _ = so.flush();
        }
        let _ = match stream {
            Stream::Stdout => so.write_all(line),
            Stream::Stderr => {
                let mut se = std::io::stderr().lock();
                let r = se.write_all(line);
                let _ = se.flush();
                r
            }
        };
        if !post.is_empty() {
            let _ = so.write_all(&post);
        }
        let _ = so.flush();
    };
    while let Some(msg) = rx.blocking_recv() {
        buf.clear();
        // Write errors (a closed terminal pipe, a full disk) are ignored: a child must never block on them.
        match msg {
            Msg::Quit => break,
            Msg::Line {
                node,
                stream,
                bytes,
            } => {
                buf.push(b'[');
                buf.extend_from_slice(names[node].as_bytes());
                buf.extend_from_slice(b"] ");
                buf.extend_from_slice(&bytes);
                buf.push(b'\n');
                emit(&mut block, stream, &buf);
                if let Some(f) = logs[node].as_mut() {
                    let _ = f.write_all(&buf[names[node].len() + 3..]);
                }
            }
            Msg::Notice { node, text } => {
                buf.extend_from_slice(SUPERVISOR_PREFIX.as_bytes());
                buf.extend_from_slice(text.as_bytes());
                buf.push(b'\n');
                emit(&mut block, Stream::Stderr, &buf);
                if let Some(f) = node.and_then(|n| logs[n].as_mut()) {
                    let _ = f.write_all(&buf);
                }
            }
            Msg::Status(lines) => match block.as_mut() {
                Some(b) => {
                    b.erase(&mut buf);
                    b.lines = lines.into_iter().map(|l| l.pretty).collect();
                    b.draw(&mut buf);
                    let mut so = std::io::stdout().lock();
                    let _ = so.write_all(&buf);
                    let _ = so.flush();
                }
                None => {
                    for l in &lines {
                        buf.extend_from_slice(STATUS_PREFIX.as_bytes());
                        buf.extend_from_slice(l.plain.as_bytes());
                        buf.push(b'\n');
                    }
                    let mut so = std::io::stdout().lock();
                    let _ = so.write_all(&buf);
                    let _ = so.flush();
                }
            },
        }
    }
    let _ = std::io::stdout().lock().flush();
}
