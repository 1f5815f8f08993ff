# Builds libtrocar_plugin_{{lib_name}}.so: the host finds a plugin by that name.
# TROCAR_SDK: the directory of trocar_plugin.h and trocar_msg.h
# (`trocar sdk path --c`); the project's own copy in include/ otherwise.
TROCAR_SDK ?= include
CC ?= cc
CFLAGS ?= -O2 -Wall -Wextra -Werror
LIB = libtrocar_plugin_{{lib_name}}.so

all: $(LIB) test_plugin

$(LIB): {{lib_name}}.c
	$(CC) $(CFLAGS) -std=c99 -shared -fPIC -I$(TROCAR_SDK) $< -o $@ -lm

# A unit test: loads the library the way the host does and steps it.
test_plugin: test_plugin.c $(LIB)
	$(CC) $(CFLAGS) -std=c99 -I$(TROCAR_SDK) test_plugin.c -o $@ -ldl -lm

test: test_plugin
	./test_plugin ./$(LIB)

clean:
	rm -f $(LIB) test_plugin

.PHONY: all test clean
