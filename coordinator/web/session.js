// The dashboard's sign-in: the API token is asked for once, checked with
// /api/whoami and kept in this tab's sessionStorage (never in a URL); every
// request and the event stream carry it as a bearer token. What the role
// may not do is hidden (body classes may-operate, may-administer).


export const TOKEN_KEY = 'shelf-fleet-token';
export const ROLE_RANK = { viewer: 0, operator: 1, admin: 2 };
export const session = { token: sessionStorage.getItem(TOKEN_KEY), name: '', role: 'viewer' };

export function signedIn(info) {
  session.name = info.name;
  session.role = info.role;
  document.body.classList.toggle('may-operate', ROLE_RANK[info.role] >= ROLE_RANK.operator);
  document.body.classList.toggle('may-administer', ROLE_RANK[info.role] >= ROLE_RANK.admin);
  document.getElementById('who').textContent = `${info.name} (${info.role})`;
  document.getElementById('login').classList.add('hidden');
  document.getElementById('app').classList.remove('hidden');
  // Signed in again after a sign-out: the pages load with the new token.
  window.dispatchEvent(new Event('shelf-signed-in'));
}

export function signOut(message) {
  session.token = null;
  sessionStorage.removeItem(TOKEN_KEY);
  document.getElementById('app').classList.add('hidden');
  document.getElementById('login').classList.remove('hidden');
  document.getElementById('login-msg').textContent = message || '';
}

// fetch with the token; a 401 (revoked or expired) asks to sign in again,
// but only while the token it was sent with is still the one held: a
// request left over from before a sign-out must not sign out the next user.
export async function authFetch(path, init = {}) {
  const token = session.token;
  // Signed out: nothing is asked for (the answer would only be a 401).
  if (!token) return new Response(null, { status: 401, statusText: 'signed out' });
  init.headers = Object.assign({}, init.headers, { authorization: `Bearer ${token}` });
  const res = await fetch(path, init);
  if (res.status === 401 && session.token === token) signOut('Your token was not accepted: sign in again.');
  return res;
}

// Resolves once a valid token is held: the stored one, or one typed in.
export function signIn() {
  return new Promise(resolve => {
    const tryToken = async (token, quiet) => {
      const res = await fetch('/api/whoami', { headers: { authorization: `Bearer ${token}` } }).catch(() => null);
      if (res && res.ok) {
        session.token = token;
        sessionStorage.setItem(TOKEN_KEY, token);
        signedIn(await res.json());
        resolve();
      } else if (!quiet) {
        document.getElementById('login-msg').textContent = res ? 'That token is not valid (or was revoked).' : 'The coordinator is unreachable.';
      } else signOut();
    };
    document.getElementById('login-form').addEventListener('submit', ev => {
      ev.preventDefault();
      const field = document.getElementById('login-token');
      tryToken(field.value.trim(), false);
      field.value = '';
    });
    if (session.token) tryToken(session.token, true); else signOut();
  });
}

// The server-sent event stream over fetch (EventSource cannot send a
// header): calls onEvent(name, data) per event and reconnects with backoff.
export function streamEvents(path, onEvent, onState) {
  let delay = 1000;
  const connect = async () => {
    try {
      const res = await authFetch(path, { headers: { accept: 'text/event-stream' } });
      if (!res.ok) throw new Error(`${res.status}`);
      onState(true);
      delay = 1000;
      const reader = res.body.pipeThrough(new TextDecoderStream()).getReader();
      let buffer = '';
      for (;;) {
        const { value, done } = await reader.read();
        if (done) break;
        buffer += value;
        let end;
        while ((end = buffer.indexOf('\n\n')) >= 0) {
          const block = buffer.slice(0, end);
          buffer = buffer.slice(end + 2);
          let name = 'message', data = '';
          for (const line of block.split('\n')) {
            if (line.startsWith('event:')) name = line.slice(6).trim();
            else if (line.startsWith('data:')) data += (data ? '\n' : '') + line.slice(5).replace(/^ /, '');
          }
          if (data) onEvent(name, data);
        }
      }
    } catch (e) { /* reconnect below */ }
    onState(false);
    if (session.token) setTimeout(connect, delay);
    delay = Math.min(delay * 2, 15000);
  };
  connect();
}

// A download that needs the token (a plain link cannot carry it).
export async function downloadWithToken(path, filename) {
  const res = await authFetch(path);
  if (!res.ok) throw new Error(`${res.status} ${res.statusText}`);
  const url = URL.createObjectURL(await res.blob());
  const a = Object.assign(document.createElement('a'), { href: url, download: filename });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
}
