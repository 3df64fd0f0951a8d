// Shared helpers of the review pages. User text is only ever set with textContent.
"use strict";

const session = { annotator: null, csrf: null, maxFoci: 1 };

async function api(method, path, body) {
  const headers = { "Accept": "application/json" };
  if (body !== undefined) headers["Content-Type"] = "application/json";
  if (method !== "GET" && session.csrf) headers["X-CSRF-Token"] = session.csrf;
  const response = await fetch(path, {
    method,
    headers,
    body: body === undefined ? undefined : JSON.stringify(body),
    credentials: "same-origin",
  });
  let data = null;
  try { data = await response.json(); } catch (_) { data = null; }
  if (response.status === 401) {
    location.href = "/login";
    throw new Error("not logged in");
  }
  return { status: response.status, ok: response.ok, data };
}

async function requireSession() {
  const r = await api("GET", "/api/session");
  session.annotator = r.data.annotator;
  session.csrf = r.data.csrf;
  session.maxFoci = r.data.max_foci;
  const who = document.getElementById("who");
  if (who) who.textContent = session.annotator;
  const logout = document.getElementById("logout");
  if (logout) {
    logout.addEventListener("click", async (e) => {
      e.preventDefault();
      await api("POST", "/api/logout", {});
      location.href = "/login";
    });
  }
}

function el(tag, text, className) {
  const e = document.createElement(tag);
  if (text !== undefined && text !== null) e.textContent = String(text);
  if (className) e.className = className;
  return e;
}

function svgEl(tag, attrs) {
  const e = document.createElementNS("http://www.w3.org/2000/svg", tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, String(v));
  return e;
}

function reviewUrl(token, pass) {
  return "/review?token=" + encodeURIComponent(token) + "&pass=" + encodeURIComponent(pass);
}

function showProgress(p) {
  const e = document.getElementById("progress");
  if (!e || !p) return;
  e.textContent = `${p.decided} of ${p.items} items reviewed · ${p.mine} by you · ${p.open_for_me} open for you`;
}
