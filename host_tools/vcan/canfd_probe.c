/* canfd_probe IFACE: proves the raw SocketCAN CAN FD API works on IFACE.
 *
 * Two CAN_RAW sockets with CAN_RAW_FD_FRAMES bound to IFACE: one writes a
 * 64-byte CAN FD frame (BRS set), the other must read back the same frame
 * within 2 s (vcan echoes to the other sockets of the interface). Also checks
 * that the interface MTU is CANFD_MTU (72). Exit 0 on success, 1 with a message
 * on stderr otherwise. Used by tests/vcan and host_tools/vcan/measure.sh. */
#include <errno.h>
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <stdio.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

static int fail(const char* what) {
  fprintf(stderr, "canfd_probe: %s: %s\n", what, strerror(errno));
  return 1;
}

static int open_fd_socket(const char* iface) {
  int s = socket(PF_CAN, SOCK_RAW, CAN_RAW);
  if (s < 0) return -1;
  int on = 1;
  if (setsockopt(s, SOL_CAN_RAW, CAN_RAW_FD_FRAMES, &on, sizeof on) < 0) return -1;
  struct ifreq ifr;
  memset(&ifr, 0, sizeof ifr);
  snprintf(ifr.ifr_name, sizeof ifr.ifr_name, "%s", iface);
  if (ioctl(s, SIOCGIFINDEX, &ifr) < 0) return -1;
  struct sockaddr_can addr;
  memset(&addr, 0, sizeof addr);
  addr.can_family = AF_CAN;
  addr.can_ifindex = ifr.ifr_ifindex;
  if (bind(s, (struct sockaddr*)&addr, sizeof addr) < 0) return -1;
  return s;
}

int main(int argc, char** argv) {
  const char* iface = argc > 1 ? argv[1] : "vcan0";
  int rx = open_fd_socket(iface);
  if (rx < 0) return fail("rx socket (socket/setsockopt CAN_RAW_FD_FRAMES/bind)");
  int tx = open_fd_socket(iface);
  if (tx < 0) return fail("tx socket");

  struct ifreq ifr;
  memset(&ifr, 0, sizeof ifr);
  snprintf(ifr.ifr_name, sizeof ifr.ifr_name, "%s", iface);
  if (ioctl(tx, SIOCGIFMTU, &ifr) < 0) return fail("SIOCGIFMTU");
  if (ifr.ifr_mtu != CANFD_MTU) {
    fprintf(stderr, "canfd_probe: %s has mtu %d, want %d (CAN FD)\n", iface, ifr.ifr_mtu, (int)CANFD_MTU);
    return 1;
  }

  struct canfd_frame out;
  memset(&out, 0, sizeof out);
  out.can_id = 0x123;
  out.len = 64;
  out.flags = CANFD_BRS;
  for (int i = 0; i < 64; ++i) out.data[i] = (unsigned char)(0xA0 + i);
  ssize_t n = write(tx, &out, sizeof out);
  if (n != (ssize_t)sizeof out) return fail("write canfd_frame");

  struct pollfd p = {.fd = rx, .events = POLLIN};
  int r = poll(&p, 1, 2000);
  if (r <= 0) {
    fprintf(stderr, "canfd_probe: no frame received on %s within 2 s\n", iface);
    return 1;
  }
  struct canfd_frame in;
  n = read(rx, &in, sizeof in);
  if (n != (ssize_t)sizeof in) {
    fprintf(stderr, "canfd_probe: read %zd bytes, want %zu (a CAN FD frame)\n", n, sizeof in);
    return 1;
  }
  if (in.can_id != out.can_id || in.len != out.len || memcmp(in.data, out.data, 64) != 0 || !(in.flags & CANFD_BRS)) {
    fprintf(stderr, "canfd_probe: received frame differs from the one sent\n");
    return 1;
  }
  printf("canfd_probe: %s ok: 64-byte CAN FD frame 0x123 (BRS) round-tripped, mtu %d\n", iface, ifr.ifr_mtu);
  return 0;
}
