ifeq ($(origin CC),default)
CC = gcc
endif
CFLAGS ?= -O3 -std=c99 -Wall

pw_tick_demo: main.c pw_tick.c pw_qp.c pw_tick_data.c pw_tick.h pw_qp.h pw_tick_config.h pw_tick_data.h
	$(CC) $(CFLAGS) -o $@ main.c pw_tick.c pw_qp.c pw_tick_data.c -lm

run: pw_tick_demo
	./pw_tick_demo states.txt

clean:
	rm -f pw_tick_demo

.PHONY: run clean
