/* One-way cache-line hand-over time between two CPUs, in nanoseconds.
 *
 * Two threads, pinned to CPUs A and B, pass a counter back and forth through one cache
 * line: each waits until the other has incremented it, then increments it in turn. Every
 * hand-over moves the line from one core's cache to the other's, so the mean time per
 * hand-over is what any data written by one thread and read by the other costs, per line.
 * On one socket with a shared last-level cache it is some tens of ns; between cores that
 * share no cache (other chiplet, other socket) a few hundred. A virtual machine's two vCPUs
 * can be moved between such placements by the host while a program runs, which is why
 * benchmarks/two_threads.py measures this next to every timing window.
 *
 *     cc -O2 -pthread coherence_latency.c -o coherence_latency
 *     ./coherence_latency [cpu_a=0] [cpu_b=1] [handovers=100000]
 *
 * Prints one number: ns per hand-over (half a round trip). Exit status 2 on bad arguments
 * or when a thread cannot be pinned.
 */
#define _GNU_SOURCE
#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

/* its own line (and the next, against adjacent-line prefetch) */
static _Alignas(128) _Atomic long token = 0;
static long rounds;
static int cpu_b;
static int pin_failed = 0;

static int pin(int cpu)
{
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(cpu, &set);
    return pthread_setaffinity_np(pthread_self(), sizeof set, &set);
}

static void *responder(void *unused)
{
    (void)unused;
    if (pin(cpu_b) != 0) {
        pin_failed = 1;
        atomic_store(&token, -1);
        return NULL;
    }
    for (long i = 0; i < rounds; i++) {
        long want = 2 * i + 1;
        while (atomic_load_explicit(&token, memory_order_acquire) != want)
            ;
        atomic_store_explicit(&token, want + 1, memory_order_release);
    }
    return NULL;
}

static double seconds(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

int main(int argc, char **argv)
{
    int cpu_a = argc > 1 ? atoi(argv[1]) : 0;
    cpu_b = argc > 2 ? atoi(argv[2]) : 1;
    long handovers = argc > 3 ? atol(argv[3]) : 100000;
    if (cpu_a < 0 || cpu_b < 0 || cpu_a == cpu_b || handovers < 2) {
        fprintf(stderr, "usage: coherence_latency [cpu_a] [cpu_b] [handovers >= 2], "
                        "two different CPUs\n");
        return 2;
    }
    rounds = handovers / 2;
    if (pin(cpu_a) != 0) {
        fprintf(stderr, "cannot pin to CPU %d\n", cpu_a);
        return 2;
    }
    pthread_t th;
    if (pthread_create(&th, NULL, responder, NULL) != 0)
        return 2;
    /* let the responder pin itself before the clock starts: it answers a first hand-over */
    atomic_store_explicit(&token, 1, memory_order_release);
    long t;
    while ((t = atomic_load_explicit(&token, memory_order_acquire)) != 2 && t != -1)
        ;
    if (pin_failed) {
        fprintf(stderr, "cannot pin to CPU %d\n", cpu_b);
        return 2;
    }
    double t0 = seconds();
    for (long i = 1; i < rounds; i++) {
        atomic_store_explicit(&token, 2 * i + 1, memory_order_release);
        while (atomic_load_explicit(&token, memory_order_acquire) != 2 * i + 2)
            ;
    }
    double dt = seconds() - t0;
    pthread_join(th, NULL);
    printf("%.1f\n", 1e9 * dt / (2.0 * (rounds - 1)));
    return 0;
}
