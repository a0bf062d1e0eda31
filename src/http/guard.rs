//! The request line of a connection's first request, checked before the HTTP server
//! parses it, so that a request line too long is answered with the API's JSON error.
//!
//! hyper answers a request line over its fixed 64 KiB limit with a bare 414 and no
//! body, before any of the service's code runs. This guard sits between the socket and
//! hyper: it holds the first request line until its end (at most
//! [`REQUEST_LINE_LIMIT`] bytes), passes it on unchanged when it fits, and otherwise
//! drops it and hands hyper `GET` [`TOO_LONG_PATH`] in its place, with the request's own
//! headers, which the router answers with 414 `uri_too_long` in the usual JSON shape.
//! After the first line the guard only passes bytes through: a later request of a
//! kept-alive connection with a line over 64 KiB still gets hyper's bare 414.

use std::io;
use std::net::SocketAddr;
use std::pin::Pin;
use std::task::{Context, Poll, ready};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};

/// Longest first request line passed to the server (method, path, query, version).
pub const REQUEST_LINE_LIMIT: usize = 16 * 1024;

/// Where a request whose line was too long is sent instead (not part of the API).
pub const TOO_LONG_PATH: &str = "/__quadflight/request-line-too-long";

enum State {
    /// Holding the first request line until its end or the limit.
    Scanning(Vec<u8>),
    /// The line was too long: dropping it up to its end.
    Discarding,
    /// Passing bytes through.
    Through,
}

/// A connection whose first request line is checked (see the module's documentation).
pub struct GuardedStream<S> {
    inner: S,
    state: State,
    /// Bytes to hand to the server before reading the socket again.
    pending: Vec<u8>,
    at: usize,
}

impl<S> GuardedStream<S> {
    /// Guard `inner`.
    pub fn new(inner: S) -> Self {
        GuardedStream {
            inner,
            state: State::Scanning(Vec::new()),
            pending: Vec::new(),
            at: 0,
        }
    }

    fn take_pending(&mut self, out: &mut ReadBuf<'_>) -> bool {
        if self.at >= self.pending.len() {
            return false;
        }
        let n = out.remaining().min(self.pending.len() - self.at);
        out.put_slice(&self.pending[self.at..self.at + n]);
        self.at += n;
        if self.at == self.pending.len() {
            self.pending.clear();
            self.at = 0;
        }
        true
    }

    /// Hand the server the stand-in request line, then `rest` (what followed the line).
    fn replace_line(&mut self, rest: &[u8]) {
        let mut replaced = format!("GET {TOO_LONG_PATH} HTTP/1.1\r\n").into_bytes();
        replaced.extend_from_slice(rest);
        self.pending = replaced;
        self.at = 0;
        self.state = State::Through;
    }

    /// Take `got`, bytes just read, into the state machine.
    fn feed(&mut self, got: &[u8]) {
        match &mut self.state {
            State::Scanning(line) => {
                let from = line.len();
                line.extend_from_slice(got);
                match line[from..].iter().position(|b| *b == b'\n') {
                    // the line ends within the limit (its CR LF not counted)
                    Some(end) if from + end <= REQUEST_LINE_LIMIT + 1 => {
                        self.pending = std::mem::take(line);
                        self.at = 0;
                        self.state = State::Through;
                    }
                    Some(end) => {
                        let rest = line[from + end + 1..].to_vec();
                        self.replace_line(&rest);
                    }
                    None if line.len() > REQUEST_LINE_LIMIT + 1 => self.state = State::Discarding,
                    None => {}
                }
            }
            State::Discarding => {
                if let Some(end) = got.iter().position(|b| *b == b'\n') {
                    self.replace_line(&got[end + 1..]);
                }
            }
            State::Through => self.pending.extend_from_slice(got),
        }
    }
}

impl<S: AsyncRead + Unpin> AsyncRead for GuardedStream<S> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        out: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = &mut *self;
        loop {
            if this.take_pending(out) {
                return Poll::Ready(Ok(()));
            }
            if let State::Through = this.state {
                return Pin::new(&mut this.inner).poll_read(cx, out);
            }
            let mut buf = [0u8; 4096];
            let mut read = ReadBuf::new(&mut buf);
            ready!(Pin::new(&mut this.inner).poll_read(cx, &mut read))?;
            let got = read.filled();
            if got.is_empty() {
                // the client ended before the line did: hand over what there is, then
                // the end
                if let State::Scanning(line) = &mut this.state {
                    this.pending = std::mem::take(line);
                    this.at = 0;
                }
                this.state = State::Through;
                if this.take_pending(out) {
                    return Poll::Ready(Ok(()));
                }
                return Poll::Ready(Ok(()));
            }
            let got = got.to_vec();
            this.feed(&got);
        }
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for GuardedStream<S> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.inner).poll_write(cx, buf)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.inner).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }
}

/// A TCP listener whose connections are [`GuardedStream`]s.
pub struct GuardedListener(pub TcpListener);

impl axum::serve::Listener for GuardedListener {
    type Io = GuardedStream<TcpStream>;
    type Addr = SocketAddr;

    async fn accept(&mut self) -> (Self::Io, Self::Addr) {
        loop {
            match self.0.accept().await {
                Ok((stream, addr)) => return (GuardedStream::new(stream), addr),
                // as axum's own listener: a failed accept (out of file descriptors, a
                // connection reset while queued) is waited out, not fatal
                Err(e) => {
                    tracing::debug!(error = %e, "accept failed");
                    tokio::time::sleep(std::time::Duration::from_millis(50)).await;
                }
            }
        }
    }

    fn local_addr(&self) -> io::Result<Self::Addr> {
        self.0.local_addr()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::io::AsyncReadExt;

    async fn through(chunks: Vec<Vec<u8>>) -> Vec<u8> {
        let (mut client, server) = tokio::io::duplex(1 << 20);
        let writer = tokio::spawn(async move {
            use tokio::io::AsyncWriteExt;
            for c in chunks {
                client.write_all(&c).await.expect("write");
                tokio::task::yield_now().await;
            }
            client.shutdown().await.expect("shutdown");
        });
        let mut g = GuardedStream::new(server);
        let mut out = Vec::new();
        g.read_to_end(&mut out).await.expect("read");
        writer.await.expect("writer");
        out
    }

    #[tokio::test]
    async fn a_line_that_fits_passes_unchanged_however_it_arrives() {
        let req =
            b"GET /v1/flights?limit=5 HTTP/1.1\r\nHost: x\r\n\r\nGET /b HTTP/1.1\r\n\r\n".to_vec();
        for split in [1, 3, 17, req.len()] {
            let chunks: Vec<Vec<u8>> = req.chunks(split).map(<[u8]>::to_vec).collect();
            assert_eq!(through(chunks).await, req, "in chunks of {split}");
        }
    }

    #[tokio::test]
    async fn a_line_too_long_becomes_the_too_long_request_with_its_headers() {
        let mut req = b"GET /v1/flights?q=".to_vec();
        req.extend(std::iter::repeat_n(b'a', 100_000));
        req.extend_from_slice(b" HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer t\r\n\r\n");
        let want =
            format!("GET {TOO_LONG_PATH} HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer t\r\n\r\n");
        // the end of the line arriving with the bytes that pass the limit, or later
        for size in [4096, 100_000, 1 << 20] {
            let chunks: Vec<Vec<u8>> = req.chunks(size).map(<[u8]>::to_vec).collect();
            let out = String::from_utf8(through(chunks).await).expect("utf-8");
            assert_eq!(out, want, "in chunks of {size}");
        }
        // a line exactly at the limit passes
        let mut fits = b"GET /".to_vec();
        fits.extend(std::iter::repeat_n(b'a', REQUEST_LINE_LIMIT - 14));
        fits.extend_from_slice(b" HTTP/1.1\r\n\r\n");
        assert_eq!(fits.len(), REQUEST_LINE_LIMIT + 4);
        assert_eq!(through(vec![fits.clone()]).await, fits);
    }

    #[tokio::test]
    async fn a_client_that_ends_mid_line_gets_its_bytes_then_the_end() {
        assert_eq!(through(vec![b"GET /v1/fl".to_vec()]).await, b"GET /v1/fl");
    }
}
