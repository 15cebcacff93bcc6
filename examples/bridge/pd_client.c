/*
 * pd_client.c - a controller for the pam-axis rig link, written from docs/protocol.md alone.
 *
 * It closes the loop of the pneumatic-muscle axis over UDP: one readings datagram in (encoder position,
 * both muscle pressures), one command datagram out (both valve voltages), per 2 ms sample. The control law
 * is deliberately simple:
 *
 *   u_diff  = kp (z_ref - z) + kd (v_ref - v)            position PD
 *           + kv v_ref + ka a_ref + kj j_ref             feed-forward of the reference
 *   u_mean  = -kpm ((p_left + p_right) / 2 - p_mean_ref) mean-pressure P loop
 *   v_left  = 5 V + u_mean + u_diff  (+ dead-band compensation, clamped to 0 .. 10 V)
 *   v_right = 5 V + u_mean - u_diff  (+ dead-band compensation, clamped to 0 .. 10 V)
 *
 * A pressure rise in the left muscle moves the carriage to +z, hence u_diff > 0 opens the left valve
 * (above 5 V: supply) and vents the right one (below 5 V: exhaust). v is the encoder's difference quotient
 * through a first-order low-pass; v_ref, a_ref and j_ref (velocity, acceleration, jerk) are central
 * differences of the reference. The reference comes from a CSV file (columns t_s, z_ref_m, p_mean_ref_pa,
 * e.g. the timeseries.csv of a pam-axis run) and is interpolated linearly at each readings' time stamp.
 * The spool of a proportional valve overlaps its ports (no flow within about +-0.1 V of 5 V): the dead-band
 * compensation adds a smooth step in the direction of each valve's command.
 *
 * Why a jerk feed-forward: a valve voltage sets a mass flow, i.e. the rate of change of a muscle pressure,
 * hence of the force on the carriage. Moving the carriage along z_ref(t) needs a force rate of about
 * m j_ref (inertia), plus terms in v_ref (the muscles' position-dependent force, their volume change) and
 * a_ref (damping): the three feed-forward terms. The PD then only corrects what the feed-forward misses.
 *
 * Link behaviour (docs/protocol.md, "A run" and "What a receiver accepts"):
 *   - hellos (seq 0, both valves at 5 V) every 50 ms until the first valid readings;
 *   - every new readings datagram is answered with a command carrying its seq; a repeated one (same seq)
 *     with the very same command again, never computed twice;
 *   - datagrams from another address are counted as foreign, anything not a valid readings datagram as
 *     malformed, an older seq as out of order, gaps in seq as lost; none of them is ever applied;
 *   - FINISHED readings: answer with a FINISHED command, print the counters, exit 0;
 *   - SAFE_STATE readings, or no valid readings for the stale limit: send SAFE_STOP commands at 5 V, print
 *     a one-line reason on stderr, exit 1.
 *
 * Standard C99 and POSIX sockets only. All packing is explicit little-endian (byte by byte, doubles through
 * memcpy of their uint64 bit pattern): it runs unchanged on a big-endian host and never casts a buffer to
 * a struct.
 *
 * Build:  cc -O2 -std=c99 -Wall -Wextra -o pd_client pd_client.c -lm
 * Run:    ./pd_client HOST PORT REFERENCE.csv [--kp X] [--kd X] [--kv X] [--ka X] [--kj X] [--kpm X]
 *                     [--deadband X] [--vel-tau-ms X] [--stale-ms X] [--connect-s X] [--out SERIES.csv]
 */
#define _POSIX_C_SOURCE 200809L

#include <errno.h>
#include <math.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/types.h>
#include <time.h>
#include <unistd.h>

/* ------------------------------------------------------------------ the protocol (docs/protocol.md) */

#define PAMX_VERSION 1u
#define PAMX_KIND_READINGS 1u
#define PAMX_KIND_COMMAND 2u
#define PAMX_READINGS_SIZE 56
#define PAMX_COMMAND_SIZE 40

#define RIG_SAFE_STATE 0x1u /* readings status bit 0 */
#define RIG_FINISHED 0x2u   /* readings status bit 1 */
#define CMD_FINISHED 0x1u   /* command status bit 0 */
#define CMD_SAFE_STOP 0x2u  /* command status bit 1 */

static const unsigned char PAMX_MAGIC[4] = {0x50, 0x41, 0x4D, 0x58}; /* "PAMX" */

#define CLOSED_V 5.0 /* the valves' closed voltage */
#define MIN_V 0.0
#define MAX_V 10.0

typedef struct {
    uint64_t seq;
    double t_s, z_m, p_left_pa, p_right_pa;
    uint32_t status;
} readings_t;

/* Little-endian loads and stores: byte by byte, independent of the host's byte order. */
static uint16_t get_u16(const unsigned char *p) { return (uint16_t)(p[0] | (p[1] << 8)); }

static uint32_t get_u32(const unsigned char *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static uint64_t get_u64(const unsigned char *p) {
    return (uint64_t)get_u32(p) | ((uint64_t)get_u32(p + 4) << 32);
}

static double get_f64(const unsigned char *p) {
    uint64_t bits = get_u64(p);
    double x;
    memcpy(&x, &bits, sizeof x); /* IEEE 754 binary64: the bit pattern is the number */
    return x;
}

static void put_u16(unsigned char *p, uint16_t v) {
    p[0] = (unsigned char)(v & 0xFFu);
    p[1] = (unsigned char)(v >> 8);
}

static void put_u32(unsigned char *p, uint32_t v) {
    int i;
    for (i = 0; i < 4; i++) p[i] = (unsigned char)((v >> (8 * i)) & 0xFFu);
}

static void put_u64(unsigned char *p, uint64_t v) {
    int i;
    for (i = 0; i < 8; i++) p[i] = (unsigned char)((v >> (8 * i)) & 0xFFu);
}

static void put_f64(unsigned char *p, double x) {
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    put_u64(p, bits);
}

/* Check a datagram completely and unpack it; returns 0 if it is a valid readings datagram, -1 if not. */
static int decode_readings(const unsigned char *buf, size_t n, readings_t *r) {
    if (n != PAMX_READINGS_SIZE) return -1;
    if (memcmp(buf, PAMX_MAGIC, 4) != 0) return -1;
    if (get_u16(buf + 4) != PAMX_VERSION || get_u16(buf + 6) != PAMX_KIND_READINGS) return -1;
    r->seq = get_u64(buf + 8);
    r->t_s = get_f64(buf + 16);
    r->z_m = get_f64(buf + 24);
    r->p_left_pa = get_f64(buf + 32);
    r->p_right_pa = get_f64(buf + 40);
    r->status = get_u32(buf + 48);
    if (get_u32(buf + 52) != 0) return -1;                        /* reserved word */
    if (r->status & ~(uint32_t)(RIG_SAFE_STATE | RIG_FINISHED)) return -1; /* unknown status bits */
    if (r->seq == 0) return -1;                                    /* readings count from 1 */
    if (!isfinite(r->t_s) || !isfinite(r->z_m) || !isfinite(r->p_left_pa) || !isfinite(r->p_right_pa))
        return -1;
    return 0;
}

/* Pack a command datagram into buf (PAMX_COMMAND_SIZE bytes). */
static void encode_command(unsigned char *buf, uint64_t seq, double v_left, double v_right, uint32_t status) {
    memcpy(buf, PAMX_MAGIC, 4);
    put_u16(buf + 4, PAMX_VERSION);
    put_u16(buf + 6, PAMX_KIND_COMMAND);
    put_u64(buf + 8, seq);
    put_f64(buf + 16, v_left);
    put_f64(buf + 24, v_right);
    put_u32(buf + 32, status);
    put_u32(buf + 36, 0); /* reserved */
}

/* ------------------------------------------------------------------ the link */

typedef struct {
    int fd;
    struct sockaddr_storage peer; /* the rig: the only sender accepted */
    socklen_t peer_len;
    /* counters */
    unsigned long long samples, lost, duplicated, out_of_order, malformed, foreign;
} link_t;

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Resolve the rig's address and open an unconnected UDP socket (so that a foreign sender is seen and
 * counted rather than filtered by the kernel). Returns 0 or -1 with a message on stderr. */
static int link_open(link_t *link, const char *host, const char *port) {
    struct addrinfo hints, *res = NULL;
    int rc;
    memset(link, 0, sizeof *link);
    memset(&hints, 0, sizeof hints);
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_DGRAM;
    hints.ai_protocol = IPPROTO_UDP;
    rc = getaddrinfo(host, port, &hints, &res);
    if (rc != 0 || res == NULL) {
        fprintf(stderr, "pd_client: cannot resolve %s:%s: %s\n", host, port, gai_strerror(rc));
        return -1;
    }
    link->fd = socket(res->ai_family, res->ai_socktype, res->ai_protocol);
    if (link->fd < 0) {
        fprintf(stderr, "pd_client: socket: %s\n", strerror(errno));
        freeaddrinfo(res);
        return -1;
    }
    memcpy(&link->peer, res->ai_addr, res->ai_addrlen);
    link->peer_len = (socklen_t)res->ai_addrlen;
    freeaddrinfo(res);
    return 0;
}

/* Is this sender the rig (same family, address and port)? */
static int is_peer(const link_t *link, const struct sockaddr_storage *from) {
    if (from->ss_family != link->peer.ss_family) return 0;
    if (from->ss_family == AF_INET) {
        const struct sockaddr_in *a = (const struct sockaddr_in *)(const void *)from;
        const struct sockaddr_in *b = (const struct sockaddr_in *)(const void *)&link->peer;
        return a->sin_port == b->sin_port && a->sin_addr.s_addr == b->sin_addr.s_addr;
    }
    if (from->ss_family == AF_INET6) {
        const struct sockaddr_in6 *a = (const struct sockaddr_in6 *)(const void *)from;
        const struct sockaddr_in6 *b = (const struct sockaddr_in6 *)(const void *)&link->peer;
        return a->sin6_port == b->sin6_port && memcmp(&a->sin6_addr, &b->sin6_addr, sizeof a->sin6_addr) == 0;
    }
    return 0;
}

static void link_send(const link_t *link, const unsigned char *buf) {
    /* UDP: a datagram that cannot go out is lost like any other; the rig resends its readings. */
    (void)sendto(link->fd, buf, PAMX_COMMAND_SIZE, 0, (const struct sockaddr *)&link->peer, link->peer_len);
}

static void send_status(const link_t *link, uint64_t seq, uint32_t status, int times) {
    unsigned char buf[PAMX_COMMAND_SIZE];
    int i;
    encode_command(buf, seq, CLOSED_V, CLOSED_V, status);
    for (i = 0; i < times; i++) link_send(link, buf);
}

/* Wait at most timeout_s for one datagram from the rig that is valid readings. Returns 1 with *r filled,
 * 0 on timeout. Foreign and malformed datagrams are counted and the wait goes on. */
static int link_receive(link_t *link, double timeout_s, readings_t *r) {
    double deadline = now_s() + timeout_s;
    unsigned char buf[2048]; /* far larger than a readings datagram: an oversized one shows as such */
    for (;;) {
        struct pollfd pfd;
        struct sockaddr_storage from;
        socklen_t from_len = sizeof from;
        ssize_t n;
        double left = deadline - now_s();
        int ms, got;
        if (left <= 0.0) return 0;
        ms = (int)ceil(left * 1e3);
        pfd.fd = link->fd;
        pfd.events = POLLIN;
        pfd.revents = 0;
        got = poll(&pfd, 1, ms);
        if (got < 0 && errno != EINTR) {
            fprintf(stderr, "pd_client: poll: %s\n", strerror(errno));
            exit(1);
        }
        if (got <= 0) continue;
        n = recvfrom(link->fd, buf, sizeof buf, 0, (struct sockaddr *)&from, &from_len);
        if (n < 0) continue; /* e.g. ECONNREFUSED from an ICMP port-unreachable: not a datagram */
        if (!is_peer(link, &from)) {
            link->foreign++;
            continue;
        }
        if (decode_readings(buf, (size_t)n, r) != 0) {
            link->malformed++;
            continue;
        }
        return 1;
    }
}

/* ------------------------------------------------------------------ the reference */

typedef struct {
    double *t, *z, *p;
    size_t n;
    size_t hint; /* index of the last interval used: the time stamps mostly go forward */
    double h;    /* mean spacing, s: the step of the central differences */
} reference_t;

/* Index of a column in a CSV header line, or -1. */
static int column_index(const char *header, const char *name) {
    int index = 0;
    size_t len = strlen(name);
    const char *p = header;
    for (;;) {
        const char *end = p + strcspn(p, ",\r\n");
        if ((size_t)(end - p) == len && strncmp(p, name, len) == 0) return index;
        if (*end != ',') return -1;
        p = end + 1;
        index++;
    }
}

static int load_reference(reference_t *ref, const char *path) {
    FILE *f = fopen(path, "r");
    char line[8192];
    int it, iz, ip, ncols;
    size_t cap = 0;
    memset(ref, 0, sizeof *ref);
    if (f == NULL) {
        fprintf(stderr, "pd_client: cannot open %s: %s\n", path, strerror(errno));
        return -1;
    }
    if (fgets(line, sizeof line, f) == NULL) {
        fprintf(stderr, "pd_client: %s is empty\n", path);
        fclose(f);
        return -1;
    }
    it = column_index(line, "t_s");
    iz = column_index(line, "z_ref_m");
    ip = column_index(line, "p_mean_ref_pa");
    if (it < 0 || iz < 0 || ip < 0) {
        fprintf(stderr, "pd_client: %s: needs the columns t_s, z_ref_m and p_mean_ref_pa\n", path);
        fclose(f);
        return -1;
    }
    ncols = (it > iz ? it : iz);
    ncols = (ncols > ip ? ncols : ip) + 1;
    while (fgets(line, sizeof line, f) != NULL) {
        double v[3] = {NAN, NAN, NAN};
        char *p = line;
        int col;
        if (line[0] == '\n' || line[0] == '\r' || line[0] == '\0') continue;
        for (col = 0; col < ncols; col++) {
            char *end;
            double x = strtod(p, &end);
            if (col == it) v[0] = end == p ? NAN : x;
            if (col == iz) v[1] = end == p ? NAN : x;
            if (col == ip) v[2] = end == p ? NAN : x;
            p = strchr(p, ',');
            if (p == NULL) break;
            p++;
        }
        if (!isfinite(v[0]) || !isfinite(v[1]) || !isfinite(v[2]) ||
            (ref->n > 0 && !(v[0] > ref->t[ref->n - 1]))) {
            fprintf(stderr, "pd_client: %s: row %zu: needs finite numbers and increasing t_s\n", path,
                    ref->n + 1);
            fclose(f);
            return -1;
        }
        if (ref->n == cap) {
            cap = cap ? 2 * cap : 4096;
            ref->t = realloc(ref->t, cap * sizeof *ref->t);
            ref->z = realloc(ref->z, cap * sizeof *ref->z);
            ref->p = realloc(ref->p, cap * sizeof *ref->p);
            if (ref->t == NULL || ref->z == NULL || ref->p == NULL) {
                fprintf(stderr, "pd_client: out of memory\n");
                exit(1);
            }
        }
        ref->t[ref->n] = v[0];
        ref->z[ref->n] = v[1];
        ref->p[ref->n] = v[2];
        ref->n++;
    }
    fclose(f);
    if (ref->n < 2) {
        fprintf(stderr, "pd_client: %s: needs at least two rows\n", path);
        return -1;
    }
    ref->h = (ref->t[ref->n - 1] - ref->t[0]) / (double)(ref->n - 1);
    return 0;
}

static void free_reference(reference_t *ref) {
    free(ref->t);
    free(ref->z);
    free(ref->p);
    memset(ref, 0, sizeof *ref);
}

/* Linear interpolation of column y at time t; held at the end values outside the table. */
static double interpolate(reference_t *ref, const double *y, double t) {
    size_t i = ref->hint;
    if (t <= ref->t[0]) return y[0];
    if (t >= ref->t[ref->n - 1]) return y[ref->n - 1];
    while (i > 0 && ref->t[i] > t) i--;
    while (i + 2 < ref->n && ref->t[i + 1] <= t) i++;
    ref->hint = i;
    return y[i] + (y[i + 1] - y[i]) * (t - ref->t[i]) / (ref->t[i + 1] - ref->t[i]);
}

/* ------------------------------------------------------------------ the controller */

typedef struct {
    double kp;        /* V/m: position error */
    double kd;        /* V/(m/s): velocity error */
    double kv;        /* V/(m/s): reference velocity feed-forward */
    double ka;        /* V/(m/s^2): reference acceleration feed-forward */
    double kj;        /* V/(m/s^3): reference jerk feed-forward */
    double kpm;       /* V/bar: mean-pressure error */
    double deadband;  /* V: valve overlap compensation */
    double vel_tau_s; /* s: time constant of the velocity filter */
} gains_t;

typedef struct {
    gains_t g;
    int started;
    double t_prev, z_prev, v_filt, z_ref_prev;
    /* the last sample, for the series and the error figure */
    double z_ref, v_left, v_right;
    int moving;
} controller_t;

static double clamp(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* Valve command around the closed voltage, with a smooth step of the overlap in the command's direction
 * (tanh over 20 mV, so that the command stays continuous through 5 V). */
static double valve_voltage(double u, double deadband) {
    return clamp(CLOSED_V + u + deadband * tanh(u / 0.02), MIN_V, MAX_V);
}

/* One control sample: the valve voltages for these readings. */
static void control_step(controller_t *c, reference_t *ref, const readings_t *r) {
    const gains_t *g = &c->g;
    double t = r->t_s, h = ref->h;
    double z_ref = interpolate(ref, ref->z, t);
    double z_plus = interpolate(ref, ref->z, t + h), z_minus = interpolate(ref, ref->z, t - h);
    double z_plus2 = interpolate(ref, ref->z, t + 2.0 * h), z_minus2 = interpolate(ref, ref->z, t - 2.0 * h);
    double v_ref = (z_plus - z_minus) / (2.0 * h);
    double a_ref = (z_plus - 2.0 * z_ref + z_minus) / (h * h);
    double j_ref = (z_plus2 - 2.0 * z_plus + 2.0 * z_minus - z_minus2) / (2.0 * h * h * h);
    double p_mean_ref = interpolate(ref, ref->p, t);
    double p_mean = 0.5 * (r->p_left_pa + r->p_right_pa);
    double u_diff, u_mean;
    if (c->started) {
        double dt = t - c->t_prev;
        if (dt > 0.0) { /* the encoder's difference quotient through a first-order low-pass */
            double raw = (r->z_m - c->z_prev) / dt;
            c->v_filt += dt / (g->vel_tau_s + dt) * (raw - c->v_filt);
        }
        c->moving = z_ref != c->z_ref_prev; /* the reference changed since the last sample */
    } else {
        c->started = 1;
        c->v_filt = 0.0;
        c->moving = 0;
    }
    c->t_prev = t;
    c->z_prev = r->z_m;
    c->z_ref_prev = z_ref;

    u_diff = g->kp * (z_ref - r->z_m) + g->kd * (v_ref - c->v_filt)
             + g->kv * v_ref + g->ka * a_ref + g->kj * j_ref;
    u_mean = -g->kpm * (p_mean - p_mean_ref) * 1e-5; /* gain per bar */
    c->z_ref = z_ref;
    c->v_left = valve_voltage(u_mean + u_diff, g->deadband);
    c->v_right = valve_voltage(u_mean - u_diff, g->deadband);
}

/* ------------------------------------------------------------------ the command line */

static void usage(void) {
    fprintf(stderr,
            "usage: pd_client HOST PORT REFERENCE.csv [--kp V/m] [--kd V/(m/s)] [--kv V/(m/s)] "
            "[--ka V/(m/s^2)] [--kj V/(m/s^3)] [--kpm V/bar] [--deadband V] [--vel-tau-ms T] [--stale-ms T] "
            "[--connect-s T] [--out SERIES.csv]\n");
}

static int parse_number(const char *flag, const char *text, double lo, double *out) {
    char *end;
    double x = strtod(text, &end);
    if (end == text || *end != '\0' || !isfinite(x) || x < lo) {
        fprintf(stderr, "pd_client: %s %s: expected a finite number >= %g\n", flag, text, lo);
        return -1;
    }
    *out = x;
    return 0;
}

static void print_counters(const link_t *link, double max_err_m, double t_s) {
    printf("pd_client: stopped at t = %.4f s\n", t_s);
    printf("samples %llu\n", link->samples);
    printf("lost %llu\n", link->lost);
    printf("duplicated %llu\n", link->duplicated);
    printf("out_of_order %llu\n", link->out_of_order);
    printf("malformed %llu\n", link->malformed);
    printf("foreign %llu\n", link->foreign);
    printf("max_error_moving_mm %.3f\n", 1e3 * max_err_m);
    fflush(stdout);
}

/* ------------------------------------------------------------------ a run */

typedef struct {
    link_t link;
    reference_t ref;
    controller_t ctl;
    FILE *out;           /* the client's series, or NULL */
    double stale_s;      /* safe stop after this long without valid readings */
    double connect_s;    /* give up after this long without the first readings */
    double max_error_m;  /* largest |z - z_ref| while the reference moves (encoder) */
} session_t;

/* Close the loop until the rig finishes (returns 0) or a stop (returns 1, one line on stderr). */
static int run_session(session_t *s) {
    link_t *link = &s->link;
    controller_t *ctl = &s->ctl;
    readings_t r;
    unsigned char last_command[PAMX_COMMAND_SIZE];
    uint64_t last_seq = 0;
    double last_valid, deadline;

    /* 1. Hellos every 50 ms until the first valid readings. */
    deadline = now_s() + s->connect_s;
    for (;;) {
        send_status(link, 0, 0, 1);
        if (link_receive(link, 0.05, &r)) break;
        if (now_s() >= deadline) {
            fprintf(stderr, "pd_client: no readings from the rig within %g s\n", s->connect_s);
            return 1;
        }
    }

    /* 2. Answer every new readings datagram; r holds the next one to handle. */
    last_valid = now_s();
    for (;;) {
        if (r.seq < last_seq) {
            link->out_of_order++; /* older than one already answered: dropped */
        } else if (r.seq == last_seq) {
            link->duplicated++; /* a resend: our answer was lost; send the same command again */
            last_valid = now_s();
            link_send(link, last_command);
        } else {
            link->samples++;
            link->lost += r.seq - last_seq - 1;
            last_seq = r.seq;
            last_valid = now_s();
            if (r.status & RIG_FINISHED) {
                send_status(link, r.seq, CMD_FINISHED, 3);
                print_counters(link, s->max_error_m, r.t_s);
                return 0;
            }
            if (r.status & RIG_SAFE_STATE) {
                send_status(link, r.seq, CMD_SAFE_STOP, 3);
                print_counters(link, s->max_error_m, r.t_s);
                fprintf(stderr, "pd_client: t = %.4f s: the rig reports its safe state\n", r.t_s);
                return 1;
            }
            control_step(ctl, &s->ref, &r);
            encode_command(last_command, r.seq, ctl->v_left, ctl->v_right, 0);
            link_send(link, last_command);
            if (ctl->moving && fabs(r.z_m - ctl->z_ref) > s->max_error_m)
                s->max_error_m = fabs(r.z_m - ctl->z_ref);
            if (s->out != NULL)
                fprintf(s->out, "%.6f,%.9g,%.9g,%.6f,%.6f\n", r.t_s, r.z_m, ctl->z_ref, ctl->v_left,
                        ctl->v_right);
        }
        /* wait for the next valid readings, at most until the stale limit */
        for (;;) {
            double left = s->stale_s - (now_s() - last_valid);
            if (left > 0.0 && link_receive(link, left, &r)) break;
            if (now_s() - last_valid >= s->stale_s) {
                send_status(link, last_seq, CMD_SAFE_STOP, 3);
                print_counters(link, s->max_error_m, ctl->t_prev);
                fprintf(stderr, "pd_client: no valid readings for %g ms: safe stop sent\n", 1e3 * s->stale_s);
                return 1;
            }
        }
    }
}

int main(int argc, char **argv) {
    /* Gains tuned on the pam-axis twin's nominal scenario (+-0.33 m at 0.8 m/s, 18 kg): about 2 mm largest
     * tracking error there; each gain can change by 10 % and it stays below 4 mm. */
    gains_t g = {19.0, 19.5, 1.0, 0.0037, 0.038, 1.1, 0.24, 1.8e-3};
    double vel_tau_ms = 1e3 * g.vel_tau_s;
    const char *out_path = NULL;
    static session_t s; /* zero-initialised */
    int i, code;

    s.stale_s = 0.05;
    s.connect_s = 10.0;
    if (argc < 4) {
        usage();
        return 2;
    }
    for (i = 4; i < argc; i++) {
        const char *flag = argv[i];
        double x;
        if (strcmp(flag, "--out") == 0 && i + 1 < argc) {
            out_path = argv[++i];
            continue;
        }
        if (i + 1 >= argc) {
            usage();
            return 2;
        }
        if (parse_number(flag, argv[i + 1], 0.0, &x) != 0) return 2;
        i++;
        if (strcmp(flag, "--kp") == 0) g.kp = x;
        else if (strcmp(flag, "--kd") == 0) g.kd = x;
        else if (strcmp(flag, "--kv") == 0) g.kv = x;
        else if (strcmp(flag, "--ka") == 0) g.ka = x;
        else if (strcmp(flag, "--kj") == 0) g.kj = x;
        else if (strcmp(flag, "--kpm") == 0) g.kpm = x;
        else if (strcmp(flag, "--deadband") == 0) g.deadband = x;
        else if (strcmp(flag, "--vel-tau-ms") == 0) vel_tau_ms = x;
        else if (strcmp(flag, "--stale-ms") == 0 && x > 0.0) s.stale_s = 1e-3 * x;
        else if (strcmp(flag, "--connect-s") == 0 && x > 0.0) s.connect_s = x;
        else {
            usage();
            return 2;
        }
    }
    g.vel_tau_s = 1e-3 * vel_tau_ms;
    s.ctl.g = g;
    if (load_reference(&s.ref, argv[3]) != 0) {
        free_reference(&s.ref);
        return 2;
    }
    if (link_open(&s.link, argv[1], argv[2]) != 0) {
        free_reference(&s.ref);
        return 2;
    }
    if (out_path != NULL) {
        s.out = fopen(out_path, "w");
        if (s.out == NULL) {
            fprintf(stderr, "pd_client: cannot write %s: %s\n", out_path, strerror(errno));
            close(s.link.fd);
            free_reference(&s.ref);
            return 2;
        }
        fprintf(s.out, "t_s,z_m,z_ref_m,valve_left_v,valve_right_v\n");
    }

    code = run_session(&s);

    if (s.out != NULL && fclose(s.out) != 0) {
        fprintf(stderr, "pd_client: cannot write %s\n", out_path);
        code = 1;
    }
    close(s.link.fd);
    free_reference(&s.ref);
    return code;
}
