// "Record" on the closed-loop animation: a WebM of one rectangle of the
// explorer's canvas. The canvas's captured stream plays into a hidden
// video, the rectangle is copied into a small canvas every frame, and
// that canvas's stream is recorded; stop() downloads the file. Bounded:
// at most 60 s at 2.5 Mbit/s (about 19 MB), then it stops by itself.
window.nidapbcRecorder = (() => {
  const MAX_SECONDS = 60;
  const BITS_PER_SECOND = 2_500_000;
  let session = null;
  const last = { size: 0, seconds: 0, type: '', width: 0, height: 0 };

  function start(x, y, width, height, fps) {
    if (session) return 'already recording';
    if (typeof MediaRecorder === 'undefined') return 'this browser cannot record video (no MediaRecorder)';
    const source = document.getElementById('the_canvas_id');
    if (!source || typeof source.captureStream !== 'function') return 'the canvas cannot be captured';
    const type = ['video/webm;codecs=vp9', 'video/webm;codecs=vp8', 'video/webm']
      .find((t) => MediaRecorder.isTypeSupported(t));
    if (!type) return 'this browser cannot record WebM';
    // Encoders want even sizes.
    const w = Math.max(2, Math.round(width) & ~1);
    const h = Math.max(2, Math.round(height) & ~1);
    const crop = document.createElement('canvas');
    crop.width = w;
    crop.height = h;
    const context = crop.getContext('2d');
    const video = document.createElement('video');
    video.muted = true;
    video.playsInline = true;
    video.srcObject = source.captureStream(fps);
    video.play().catch(() => {});
    const chunks = [];
    const recorder = new MediaRecorder(crop.captureStream(fps), {
      mimeType: type,
      videoBitsPerSecond: BITS_PER_SECOND,
    });
    recorder.ondataavailable = (e) => {
      if (e.data && e.data.size > 0) chunks.push(e.data);
    };
    const s = { recorder, chunks, video, type, w, h, started: performance.now(), raf: 0, timer: 0 };
    const copy = () => {
      if (video.readyState >= 2) context.drawImage(video, x, y, w, h, 0, 0, w, h);
      s.raf = requestAnimationFrame(copy);
    };
    copy();
    recorder.start(1000);
    s.timer = setTimeout(() => stop(true), MAX_SECONDS * 1000);
    session = s;
    return '';
  }

  // Stops; resolves to { size, seconds, type, width, height } once the
  // file is complete, and downloads it if asked.
  function stop(download = true) {
    const s = session;
    if (!s) return Promise.resolve(last);
    session = null;
    clearTimeout(s.timer);
    cancelAnimationFrame(s.raf);
    return new Promise((resolve) => {
      s.recorder.onstop = () => {
        s.video.srcObject.getTracks().forEach((t) => t.stop());
        const blob = new Blob(s.chunks, { type: s.type.split(';')[0] });
        Object.assign(last, {
          size: blob.size,
          seconds: (performance.now() - s.started) / 1000,
          type: blob.type,
          width: s.w,
          height: s.h,
        });
        if (download && blob.size > 0) {
          const url = URL.createObjectURL(blob);
          const a = document.createElement('a');
          a.href = url;
          a.download = 'nidapbc-closed-loop.webm';
          a.click();
          setTimeout(() => URL.revokeObjectURL(url), 10_000);
        }
        resolve(last);
      };
      s.recorder.stop();
    });
  }

  // Seconds recorded so far, or -1 when not recording.
  function recording() {
    return session ? (performance.now() - session.started) / 1000 : -1;
  }

  return { start, stop, recording, last };
})();
