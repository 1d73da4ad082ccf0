# The same consumer with pkg-config: make PKG_CONFIG_PATH=PREFIX/lib/pkgconfig
CFLAGS += $(shell pkg-config --cflags vtdyn)
LDLIBS += $(shell pkg-config --libs vtdyn)
all: embed_pc urdf_arm_pc host_sim_pc
embed_pc: ../embed.c
	$(CC) $(CFLAGS) -o $@ $< $(LDLIBS)
urdf_arm_pc: ../urdf_arm.c
	$(CC) $(CFLAGS) -o $@ $< $(LDLIBS)
host_sim_pc: ../host_sim.c
	$(CC) $(CFLAGS) -o $@ $< $(LDLIBS) -lm
clean:
	rm -f embed_pc urdf_arm_pc host_sim_pc
