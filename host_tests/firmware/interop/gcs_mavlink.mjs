// A ground station made of node-mavlink (an independent implementation): listens on UDP
// 127.0.0.1:PORT for `ahrs run --output mavlink@udp:127.0.0.1:PORT`, answers to the address the
// stream comes from (as QGroundControl does), and runs the parameter and command exchanges:
//   PARAM_REQUEST_LIST -> every PARAM_VALUE (count, indexes 0..count-1, names);
//   PARAM_REQUEST_READ HEARTBEAT_HZ; PARAM_SET HEARTBEAT_HZ = 4 (accepted) and = 50 (refused: 4 again);
//   COMMAND_LONG MAV_CMD_REQUEST_MESSAGE(ATTITUDE) -> ACCEPTED, (9999) -> DENIED, an unknown command -> UNSUPPORTED;
//   messages for another component are not answered.
// Prints one JSON line {"ok": true, ...} or {"ok": false, "why": ...}; exits 0 / 1. Bounded: TIMEOUT_MS.
// Usage: node gcs_mavlink.mjs PORT SYSID COMPID [TIMEOUT_MS]
import dgram from 'dgram'
import { PassThrough } from 'stream'
import { MavLinkPacketSplitter, MavLinkPacketParser, MavLinkProtocolV2, minimal, common } from 'node-mavlink'

const [port, sysid, compid] = process.argv.slice(2, 5).map(Number)
const timeoutMs = Number(process.argv[5] || 15000)
const REGISTRY = { ...minimal.REGISTRY, ...common.REGISTRY }
const proto = new MavLinkProtocolV2(255, 190)
let seq = 0
let peer = null
const sock = dgram.createSocket('udp4')
const bytes = new PassThrough()
const reader = bytes.pipe(new MavLinkPacketSplitter()).pipe(new MavLinkPacketParser())
const waiters = []
const seen = { heartbeats: 0, attitude: 0 }

function finish(ok, extra) {
  process.stdout.write(JSON.stringify({ ok, ...extra, seen }) + '\n', () => process.exit(ok ? 0 : 1))
}
setTimeout(() => finish(false, { why: `timeout after ${timeoutMs} ms` }), timeoutMs).unref()

reader.on('data', (p) => {
  const clazz = REGISTRY[p.header.msgid]
  if (!clazz) return
  const m = p.protocol.data(p.payload, clazz)
  if (p.header.msgid === minimal.Heartbeat.MSG_ID) seen.heartbeats++
  if (p.header.msgid === common.Attitude.MSG_ID) seen.attitude++
  for (const w of [...waiters]) {
    if (w.test(p.header, m)) {
      waiters.splice(waiters.indexOf(w), 1)
      w.resolve({ header: p.header, m })
    }
  }
})
sock.on('message', (buf, rinfo) => {
  peer = rinfo
  bytes.write(buf)
})

function send(msg) {
  sock.send(proto.serialize(msg, seq++ & 255), peer.port, peer.address)
}
function wait(test, ms = 3000) {
  return new Promise((resolve, reject) => {
    const w = { test, resolve }
    waiters.push(w)
    setTimeout(() => {
      const i = waiters.indexOf(w)
      if (i >= 0) {
        waiters.splice(i, 1)
        reject(new Error('no answer'))
      }
    }, ms).unref()
  })
}
const isParam = (name) => (h, m) => h.msgid === common.ParamValue.MSG_ID && m.paramId === name
const isAck = (cmd) => (h, m) => h.msgid === common.CommandAck.MSG_ID && m.command === cmd

async function paramList() {
  const got = new Map()
  let count = -1
  const done = new Promise((resolve) => {
    const w = {
      test: (h, m) => {
        if (h.msgid !== common.ParamValue.MSG_ID) return false
        count = m.paramCount
        got.set(m.paramIndex, { name: m.paramId, value: m.paramValue })
        return got.size >= count
      },
      resolve,
    }
    waiters.push(w)
  })
  const req = new common.ParamRequestList()
  req.targetSystem = sysid
  req.targetComponent = compid
  send(req)
  await Promise.race([done, new Promise((_, rej) => setTimeout(() => rej(new Error('list incomplete')), 4000).unref())])
  return { count, params: [...got.entries()].sort((a, b) => a[0] - b[0]).map(([i, v]) => ({ index: i, ...v })) }
}
function paramSet(name, value) {
  const m = new common.ParamSet()
  m.targetSystem = sysid
  m.targetComponent = compid
  m.paramId = name
  m.paramValue = value
  m.paramType = common.MavParamType.REAL32
  send(m)
  return wait(isParam(name))
}
function command(cmd, p1, targetComponent = compid) {
  const m = new common.CommandLong()
  m.targetSystem = sysid
  m.targetComponent = targetComponent
  m.command = cmd
  m._param1 = p1
  m.confirmation = 0
  send(m)
  return wait(isAck(cmd))
}

async function main() {
  // the first HEARTBEAT from the component: its address is where the answers go
  await wait((h) => h.msgid === minimal.Heartbeat.MSG_ID && h.sysid === sysid && h.compid === compid, 5000)
  const list = await paramList()
  if (list.params.length !== list.count) return finish(false, { why: 'list count', list })
  list.params.forEach((p, i) => {
    if (p.index !== i) throw new Error(`index ${p.index} at ${i}`)
    if (p.name.length > 16) throw new Error(`name ${p.name} longer than 16`)
  })
  const rr = new common.ParamRequestRead()
  rr.targetSystem = sysid
  rr.targetComponent = compid
  rr.paramId = 'HEARTBEAT_HZ'
  rr.paramIndex = -1
  send(rr)
  const read = (await wait(isParam('HEARTBEAT_HZ'))).m.paramValue
  const accepted = (await paramSet('HEARTBEAT_HZ', 4)).m.paramValue
  const refused = (await paramSet('HEARTBEAT_HZ', 50)).m.paramValue
  const reqMsg = (await command(common.MavCmd.REQUEST_MESSAGE, common.Attitude.MSG_ID)).m.result
  const reqUnknown = (await command(common.MavCmd.REQUEST_MESSAGE, 9999)).m.result
  const unsupported = (await command(common.MavCmd.COMPONENT_ARM_DISARM, 1)).m.result
  // addressed to component 1 (not ours): no answer
  let otherAnswered = true
  try {
    await command(common.MavCmd.COMPONENT_ARM_DISARM, 1, compid === 1 ? 2 : 1)
  } catch {
    otherAnswered = false
  }
  finish(true, {
    count: list.count,
    names: list.params.map((p) => p.name),
    values: Object.fromEntries(list.params.map((p) => [p.name, p.value])),
    read,
    accepted,
    refused,
    acks: { request_message: reqMsg, request_unknown: reqUnknown, unsupported },
    results: { accepted: common.MavResult.ACCEPTED, denied: common.MavResult.DENIED, unsupported: common.MavResult.UNSUPPORTED },
    otherAnswered,
  })
}

sock.bind(port, '127.0.0.1', () => {
  main().catch((e) => finish(false, { why: String(e && e.message ? e.message : e) }))
})
