#!/usr/bin/env python3
"""Drive report.html in headless Chromium over the DevTools protocol (stdlib only).

usage: cdp_report.py CHROMIUM REPORT.html STEP_INDEX SCREENSHOT.png

Loads the page, moves the step slider to STEP_INDEX (sets its value and fires the
'input' event a user's drag fires), reads what the page then shows (the candidate
table's rows and the step they belong to, the candidate circles drawn), takes a
screenshot, and prints one JSON object: {"errors": [...], "rows": N, "row_steps": [...],
"circles": N, "head": "...", "label": "..."}. Console errors and uncaught exceptions
are collected from the start of the load. Exit 0 when it ran, 3 when the browser failed.
"""
import base64, json, os, socket, struct, subprocess, sys, tempfile, time, urllib.request


class WS:
    """The smallest websocket client that CDP needs: text frames, client masking."""

    def __init__(self, url):
        assert url.startswith('ws://')
        hostport, path = url[5:].split('/', 1)
        host, port = hostport.split(':')
        self.s = socket.create_connection((host, int(port)), timeout=30)
        key = base64.b64encode(os.urandom(16)).decode()
        self.s.sendall(('GET /%s HTTP/1.1\r\nHost: %s\r\nUpgrade: websocket\r\n'
                        'Connection: Upgrade\r\nSec-WebSocket-Key: %s\r\n'
                        'Sec-WebSocket-Version: 13\r\n\r\n' % (path, hostport, key)).encode())
        hdr = b''
        while b'\r\n\r\n' not in hdr:
            c = self.s.recv(1)
            if not c:
                raise IOError('websocket handshake: connection closed')
            hdr += c
        if b' 101 ' not in hdr.split(b'\r\n')[0]:
            raise IOError('websocket handshake refused: %r' % hdr[:80])
        self.buf = b''

    def send(self, obj):
        data = json.dumps(obj).encode()
        n = len(data)
        head = bytes([0x81])
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 65536:
            head += bytes([0x80 | 126]) + struct.pack('>H', n)
        else:
            head += bytes([0x80 | 127]) + struct.pack('>Q', n)
        mask = os.urandom(4)
        self.s.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))

    def _read(self, n):
        while len(self.buf) < n:
            c = self.s.recv(65536)
            if not c:
                raise IOError('websocket closed')
            self.buf += c
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def recv(self):
        msg = b''
        while True:
            b0, b1 = self._read(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack('>H', self._read(2))[0]
            elif n == 127:
                n = struct.unpack('>Q', self._read(8))[0]
            payload = self._read(n)
            op = b0 & 0x0F
            if op in (0, 1, 2):
                msg += payload
                if b0 & 0x80:
                    return json.loads(msg.decode())
            # ping/pong/close frames are ignored (CDP does not send them here)


def main():
    chromium, page, step, shot = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
    prof = tempfile.mkdtemp(prefix='nbv_cdp_')
    proc = subprocess.Popen([chromium, '--headless', '--no-sandbox', '--disable-gpu',
                             '--remote-debugging-port=0', '--user-data-dir=' + prof,
                             '--window-size=1600,1100', 'about:blank'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        port = None
        for _ in range(300):  # DevToolsActivePort appears when the browser listens
            try:
                with open(os.path.join(prof, 'DevToolsActivePort')) as f:
                    port = int(f.readline())
                break
            except (OSError, ValueError):
                time.sleep(0.1)
        if port is None:
            print(json.dumps({'fatal': 'chromium did not start'}))
            return 3
        targets = json.load(urllib.request.urlopen('http://127.0.0.1:%d/json' % port))
        ws = WS([t for t in targets if t.get('type') == 'page'][0]['webSocketDebuggerUrl'])
        seq = [0]
        errors = []

        def call(method, params=None):
            seq[0] += 1
            ws.send({'id': seq[0], 'method': method, 'params': params or {}})
            while True:
                m = ws.recv()
                if m.get('method') == 'Runtime.exceptionThrown':
                    d = m['params']['exceptionDetails']
                    errors.append('exception: ' + d.get('exception', {}).get('description', d.get('text', '')))
                elif m.get('method') == 'Runtime.consoleAPICalled' and m['params']['type'] in ('error', 'assert'):
                    errors.append('console: ' + ' '.join(str(a.get('value', a.get('description', ''))) for a in m['params']['args']))
                elif m.get('method') == 'Log.entryAdded' and m['params']['entry']['level'] == 'error':
                    errors.append('log: ' + m['params']['entry']['text'])
                if m.get('id') == seq[0]:
                    if 'error' in m:
                        raise IOError('%s: %s' % (method, m['error']))
                    return m.get('result', {})

        call('Runtime.enable')
        call('Log.enable')
        call('Page.enable')
        call('Page.navigate', {'url': 'file://' + os.path.abspath(page)})
        for _ in range(200):
            r = call('Runtime.evaluate', {'expression': 'document.readyState', 'returnByValue': True})
            if r['result'].get('value') == 'complete':
                break
            time.sleep(0.05)
        move = ("(function(){var s=document.getElementById('step');s.value=%d;"
                "s.dispatchEvent(new Event('input',{bubbles:true}));"
                "var rows=[].slice.call(document.querySelectorAll('#candrows tr'));"
                "return JSON.stringify({rows:rows.length,row_steps:rows.map(function(r){return Number(r.getAttribute('data-step'))}),"
                "circles:document.querySelectorAll('#cands circle.cand').length,"
                "head:document.getElementById('candhead').textContent,"
                "label:document.getElementById('steplabel').textContent,"
                "slider:Number(s.value)});})()" % step)
        r = call('Runtime.evaluate', {'expression': move, 'returnByValue': True})
        if 'exceptionDetails' in r:
            errors.append('evaluate: ' + str(r['exceptionDetails'].get('text')))
            out = {}
        else:
            out = json.loads(r['result']['value'])
        img = call('Page.captureScreenshot', {'format': 'png'})
        with open(shot, 'wb') as f:
            f.write(base64.b64decode(img['data']))
        out['errors'] = errors
        print(json.dumps(out))
        return 0
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
        subprocess.call(['rm', '-rf', prof])


if __name__ == '__main__':
    sys.exit(main())
