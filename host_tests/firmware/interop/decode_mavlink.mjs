// Decodes a MAVLink byte stream (stdin or a file) with node-mavlink, an independent implementation.
// Prints one JSON object per decoded packet, then a final {"summary": ...} line.
// Usage: node decode_mavlink.mjs [FILE [IDLE_MS]]   (a pty never ends: stop after IDLE_MS without data,
// counted from the first byte; default 2000)
import fs from 'fs'
import tty from 'tty'
import { MavLinkPacketSplitter, MavLinkPacketParser, minimal, common } from 'node-mavlink'

const REGISTRY = { ...minimal.REGISTRY, ...common.REGISTRY }
let crcErrors = 0
const splitter = new MavLinkPacketSplitter({}, { onCrcError: () => { crcErrors++ } })
// A tty (the pty) is read through libuv's tty handle: a blocking fs read on a tty would keep the
// process from exiting.
function open(path) {
  if (!path) return process.stdin
  const fd = fs.openSync(path, 'r')
  return tty.isatty(fd) ? new tty.ReadStream(fd) : fs.createReadStream(null, { fd })
}
const input = open(process.argv[2])
const idleMs = Number(process.argv[3] || 2000)
let idleTimer = null
let done = false
function finish() {
  if (done) return
  done = true
  process.stdout.write(JSON.stringify({ summary: { packets, crcErrors, counts } }) + '\n', () => process.exit(0))
}
input.on('data', () => {
  if (idleTimer) clearTimeout(idleTimer)
  idleTimer = setTimeout(finish, idleMs)
})
input.on('error', finish)
const reader = input.pipe(splitter).pipe(new MavLinkPacketParser())
const counts = {}
let packets = 0
reader.on('data', (p) => {
  packets++
  const id = p.header.msgid
  counts[id] = (counts[id] || 0) + 1
  const out = { magic: p.header.magic, seq: p.header.seq, sysid: p.header.sysid, compid: p.header.compid, msgid: id,
                len: p.header.payloadLength }
  const clazz = REGISTRY[id]
  if (clazz) {
    const d = p.protocol.data(p.payload, clazz)
    for (const [k, v] of Object.entries(d)) out[k] = typeof v === 'bigint' ? Number(v) : v
  }
  process.stdout.write(JSON.stringify(out) + '\n')
})
reader.on('end', finish)
