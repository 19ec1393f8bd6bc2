/* Linux HAL: see bc_hal.h. */
#include "bc_hal.h"

#include <errno.h>
#include <net/if.h>
#include <poll.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>
#include <fcntl.h>
#include <linux/can.h>
#include <linux/can/raw.h>

static volatile sig_atomic_t g_stop;

static void on_signal(int sig) {
    (void)sig;
    g_stop = 1;
}

void bc_hal_signals_install(void) {
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = 0;  /* no SA_RESTART: blocking calls return EINTR, loops see the flag */
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);
}

int bc_hal_rt_setup(int prio) {
    struct sched_param sp;
    memset(&sp, 0, sizeof sp);
    sp.sched_priority = prio;
    if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0) return -errno;
    if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) return -errno;
    return 0;
}

int bc_hal_stop_requested(void) { return g_stop != 0; }

uint64_t bc_hal_now_us(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000u + (uint64_t)ts.tv_nsec / 1000u;
}

int bc_hal_sleep_until_us(uint64_t t_us) {
    struct timespec ts;
    int rc;
    ts.tv_sec = (time_t)(t_us / 1000000u);
    ts.tv_nsec = (long)(t_us % 1000000u) * 1000L;
    do {
        rc = clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL);
    } while (rc == EINTR && !g_stop);
    return rc != 0;
}

int bc_hal_wait_readable(int fd, int64_t timeout_us) {
    struct pollfd p;
    int ms, rc;
    p.fd = fd;
    p.events = POLLIN;
    p.revents = 0;
    if (timeout_us < 0) ms = -1;
    else ms = (int)((timeout_us + 999) / 1000);
    rc = poll(&p, 1, ms);
    if (rc < 0) return errno == EINTR ? 0 : -errno;
    return rc > 0 && (p.revents & POLLIN) ? 1 : (rc > 0 ? -EIO : 0);
}

int bc_hal_can_open(const char *ifname, const uint32_t *ids, int n_ids) {
    struct sockaddr_can addr;
    struct ifreq ifr;
    struct can_filter flt[16];
    int fd, i, fl;
    if (n_ids > 16) return -EINVAL;
    fd = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (fd < 0) {
        fprintf(stderr, "bc_fw: socket(PF_CAN): %s\n", strerror(errno));
        return -errno;
    }
    memset(&ifr, 0, sizeof ifr);
    strncpy(ifr.ifr_name, ifname, IFNAMSIZ - 1);
    if (ioctl(fd, SIOCGIFINDEX, &ifr) < 0) {
        int e = errno;
        fprintf(stderr, "bc_fw: CAN interface %s: %s\n", ifname, strerror(e));
        close(fd);
        return -e;
    }
    for (i = 0; i < n_ids; i++) {
        flt[i].can_id = ids[i];
        flt[i].can_mask = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG;
    }
    if (setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, flt,
                   (socklen_t)((size_t)n_ids * sizeof flt[0])) < 0) {
        int e = errno;
        fprintf(stderr, "bc_fw: CAN_RAW_FILTER: %s\n", strerror(e));
        close(fd);
        return -e;
    }
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    addr.can_ifindex = ifr.ifr_ifindex;
    if (bind(fd, (struct sockaddr *)&addr, sizeof addr) < 0) {
        int e = errno;
        fprintf(stderr, "bc_fw: bind %s: %s\n", ifname, strerror(e));
        close(fd);
        return -e;
    }
    fl = fcntl(fd, F_GETFL, 0);
    fcntl(fd, F_SETFL, fl | O_NONBLOCK);
    return fd;
}

int bc_hal_can_send(int fd, const bc_can_frame_t *f) {
    struct can_frame cf;
    ssize_t n;
    memset(&cf, 0, sizeof cf);
    cf.can_id = f->id & CAN_SFF_MASK;
    cf.can_dlc = f->dlc > 8 ? 8 : f->dlc;
    memcpy(cf.data, f->data, 8);
    n = write(fd, &cf, sizeof cf);
    if (n < 0) return -errno;
    return n == (ssize_t)sizeof cf ? 0 : -EIO;
}

int bc_hal_can_recv(int fd, bc_can_frame_t *f) {
    struct can_frame cf;
    for (;;) {
        ssize_t n = read(fd, &cf, sizeof cf);
        if (n < 0) return (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) ? 0 : -errno;
        if (n < (ssize_t)sizeof cf) continue;
        if (cf.can_id & (CAN_ERR_FLAG | CAN_RTR_FLAG | CAN_EFF_FLAG)) continue;
        f->id = cf.can_id & CAN_SFF_MASK;
        f->dlc = cf.can_dlc > 8 ? 8 : cf.can_dlc;
        memset(f->data, 0, 8);
        memcpy(f->data, cf.data, f->dlc);
        return 1;
    }
}

void bc_hal_can_close(int fd) {
    if (fd >= 0) close(fd);
}

int bc_hal_next_deadline(uint64_t *next, uint64_t period_us) {
    uint64_t now = bc_hal_now_us();
    *next += period_us;
    if (now <= *next) return 0;
    *next = now - (now - *next) % period_us + period_us;
    return 1;
}
