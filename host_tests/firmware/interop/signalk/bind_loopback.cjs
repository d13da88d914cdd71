// Preloaded into signalk-server by interop_test.sh (node -r): every TCP server and UDP socket it
// opens without an address binds 127.0.0.1 (the tests bind loopback only; signalk-server has no
// option for its HTTP server's address).
'use strict'
const net = require('net')
const dgram = require('dgram')
const listen = net.Server.prototype.listen
net.Server.prototype.listen = function (...args) {
  if (typeof args[0] === 'number' || (typeof args[0] === 'string' && /^\d+$/.test(args[0]))) {
    if (typeof args[1] !== 'string') args.splice(1, 0, '127.0.0.1')
  } else if (args[0] && typeof args[0] === 'object' && !args[0].path && !args[0].host) {
    args[0] = { ...args[0], host: '127.0.0.1' }
  }
  return listen.apply(this, args)
}
const bind = dgram.Socket.prototype.bind
dgram.Socket.prototype.bind = function (...args) {
  if (typeof args[0] === 'number' || (typeof args[0] === 'string' && /^\d+$/.test(args[0]))) {
    if (typeof args[1] !== 'string') args.splice(1, 0, '127.0.0.1')
  } else if (args[0] && typeof args[0] === 'object' && !args[0].address) {
    args[0] = { ...args[0], address: '127.0.0.1' }
  }
  return bind.apply(this, args)
}
