"""Every Quake II protocol constant the demo readers use, in one place.

Values follow id Software's ``qcommon/qcommon.h``, ``game/q_shared.h`` and
``client/cl_tent.c`` (protocol 34) and q2pro's ``inc/common/protocol.h``; each
was checked against the shared corpus (e.g. ``svc_spawnbaseline`` is 14, not
22: the first block of every corpus .dm2 is ``12, 13..., 14...``).

Wire primitives (little-endian): byte u8, char i8, short i16, long i32,
string NUL-terminated, coord i16/8 units, pos 3 coords, angle i8*360/256,
angle16 i16*360/65536, dir u8 index into the 162 byte normals.
"""

from __future__ import annotations

from enum import IntEnum, IntFlag

# --------------------------------------------------------------------------
# Protocol versions
# --------------------------------------------------------------------------

PROTOCOL_VERSION_OLD = 26  # retail 3.05 and earlier: no suppress-count byte in svc_frame
PROTOCOL_VERSION_DEFAULT = 34  # id Software 3.20, the one .dm2 protocol we decode
PROTOCOL_VERSION_R1Q2 = 35
PROTOCOL_VERSION_Q2PRO = 36
PROTOCOL_VERSION_MVD = 37  # Q2PRO multi-view demos
PROTOCOL_VERSION_KMQ2 = 56  # KMQuake2
PROTOCOL_VERSION_RERELEASE = 2023  # the 2023 Nightdive re-release

PROTOCOL_NAMES: dict[int, str] = {
    PROTOCOL_VERSION_OLD: "old retail (26)",
    PROTOCOL_VERSION_DEFAULT: "id Software (34)",
    PROTOCOL_VERSION_R1Q2: "R1Q2 (35)",
    PROTOCOL_VERSION_Q2PRO: "Q2PRO (36)",
    PROTOCOL_VERSION_MVD: "Q2PRO MVD (37)",
    PROTOCOL_VERSION_KMQ2: "KMQuake2 (56)",
    PROTOCOL_VERSION_RERELEASE: "Quake II re-release (2023)",
}


def protocol_name(protocol: int) -> str:
    """Human name of a protocol number, for error messages."""
    return PROTOCOL_NAMES.get(protocol, f"unknown ({protocol})")


def DM2_SUPPORTED(protocol: int) -> bool:  # noqa: N802 - mirrors q2pro's macro names
    """Protocols the .dm2 decoder reads."""
    return protocol == PROTOCOL_VERSION_DEFAULT


def MVD_SUPPORTED(protocol: int) -> bool:  # noqa: N802
    """Protocols the .mvd2 decoder reads."""
    return protocol == PROTOCOL_VERSION_MVD


# --------------------------------------------------------------------------
# File framing
# --------------------------------------------------------------------------

DM2_END_OF_DEMO = -1  # int32 block length that ends a .dm2
MAX_MSGLEN = 0x10000  # a block beyond 64 KiB is not a demo block
GZIP_MAGIC = b"\x1f\x8b"
MVD_MAGIC = b"MVD2"

FRAME_TIME_S = 0.1  # server frames are 100 ms apart
UPDATE_BACKUP = 16  # frames a client keeps for delta decoding
UPDATE_MASK = UPDATE_BACKUP - 1

# --------------------------------------------------------------------------
# Server -> client messages
# --------------------------------------------------------------------------


class Svc(IntEnum):
    """Server-to-client message opcodes (protocol 34)."""

    BAD = 0
    MUZZLEFLASH = 1  # i16 entity, u8 weapon (| MZ_SILENCED)
    MUZZLEFLASH2 = 2  # i16 entity, u8 monster flash number
    TEMP_ENTITY = 3  # u8 type, payload by type (TE_PAYLOADS)
    LAYOUT = 4  # string
    INVENTORY = 5  # MAX_ITEMS x i16
    NOP = 6  # nothing
    DISCONNECT = 7  # nothing; ends the demo
    RECONNECT = 8  # nothing
    SOUND = 9  # u8 flags, u8 soundnum, [u8 vol] [u8 attn] [u8 ofs] [i16 ent<<3|chan] [pos]
    PRINT = 10  # u8 level, string
    STUFFTEXT = 11  # string (console command; never executed by us)
    SERVERDATA = 12  # i32 protocol, i32 servercount, u8 attract, string gamedir,
    #                  i16 playernum, string level name
    CONFIGSTRING = 13  # i16 index, string
    SPAWNBASELINE = 14  # entity bits + delta from the zero state
    CENTERPRINT = 15  # string
    DOWNLOAD = 16  # i16 size, u8 percent, size bytes (size -1: none)
    PLAYERINFO = 17  # only inside svc_frame: u16 PS bits, fields, u32 stat mask, i16 per stat
    PACKETENTITIES = 18  # only inside svc_frame: entity deltas until number 0
    DELTAPACKETENTITIES = 19  # never sent in protocol 34
    FRAME = 20  # i32 serverframe, i32 deltaframe, u8 suppress, u8 n, n areabits bytes


# --------------------------------------------------------------------------
# Entity state delta bits (U_*)
# --------------------------------------------------------------------------


class U(IntFlag):
    """Entity delta bits; 1-4 header bytes, each 0x80 bit announces the next."""

    ORIGIN1 = 1 << 0
    ORIGIN2 = 1 << 1
    ANGLE2 = 1 << 2
    ANGLE3 = 1 << 3
    FRAME8 = 1 << 4  # frame is a byte
    EVENT = 1 << 5
    REMOVE = 1 << 6  # drop the entity from this frame
    MOREBITS1 = 1 << 7  # a second header byte follows
    NUMBER16 = 1 << 8  # entity number is i16, else u8
    ORIGIN3 = 1 << 9
    ANGLE1 = 1 << 10
    MODEL = 1 << 11
    RENDERFX8 = 1 << 12
    # 1 << 13 is unused in protocol 34
    EFFECTS8 = 1 << 14
    MOREBITS2 = 1 << 15  # a third header byte follows
    SKIN8 = 1 << 16
    FRAME16 = 1 << 17  # frame is i16
    RENDERFX16 = 1 << 18  # with RENDERFX8: i32
    EFFECTS16 = 1 << 19  # with EFFECTS8: i32
    MODEL2 = 1 << 20
    MODEL3 = 1 << 21
    MODEL4 = 1 << 22
    MOREBITS3 = 1 << 23  # a fourth header byte follows
    OLDORIGIN = 1 << 24  # pos, for lerping beams
    SKIN16 = 1 << 25  # with SKIN8: i32
    SOUND = 1 << 26
    SOLID = 1 << 27  # i16 packed bbox


# --------------------------------------------------------------------------
# Player state delta bits (PS_*), in wire order
# --------------------------------------------------------------------------


class PS(IntFlag):
    """Playerstate delta bits (u16); fields follow in this order."""

    M_TYPE = 1 << 0  # u8 pm_type
    M_ORIGIN = 1 << 1  # 3 x i16 (1/8)
    M_VELOCITY = 1 << 2  # 3 x i16 (1/8)
    M_TIME = 1 << 3  # u8 pm_time
    M_FLAGS = 1 << 4  # u8 pm_flags
    M_GRAVITY = 1 << 5  # i16
    M_DELTA_ANGLES = 1 << 6  # 3 x i16 angle16
    VIEWOFFSET = 1 << 7  # 3 x i8 (/4)
    VIEWANGLES = 1 << 8  # 3 x i16 angle16
    KICKANGLES = 1 << 9  # 3 x i8 (/4)
    BLEND = 1 << 10  # 4 x u8 (/255); read after the gun fields
    FOV = 1 << 11  # u8; after blend
    WEAPONINDEX = 1 << 12  # u8 gunindex; read before blend
    WEAPONFRAME = 1 << 13  # u8 gunframe, 3 x i8 gunoffset (/4), 3 x i8 gunangles (/4)
    RDFLAGS = 1 << 14  # u8; last


MAX_STATS = 32

# baseq2 stat slots (game/q_shared.h); mods may use them differently
STAT_HEALTH_ICON = 0
STAT_HEALTH = 1
STAT_AMMO_ICON = 2
STAT_AMMO = 3
STAT_ARMOR_ICON = 4
STAT_ARMOR = 5
STAT_SELECTED_ICON = 6
STAT_PICKUP_ICON = 7
STAT_PICKUP_STRING = 8  # a configstring index (CS_ITEMS + item)
STAT_TIMER_ICON = 9
STAT_TIMER = 10
STAT_HELPICON = 11
STAT_SELECTED_ITEM = 12
STAT_LAYOUTS = 13
STAT_FRAGS = 14
STAT_FLASHES = 15
STAT_CHASE = 16
STAT_SPECTATOR = 17

# player_state_t pmove: pm_type (pmtype_t) and pm_flags bits (game/q_shared.h)
PM_NORMAL, PM_SPECTATOR, PM_DEAD, PM_GIB, PM_FREEZE = range(5)  # PM_NORMAL: alive, in the game
PMF_DUCKED = 1
PMF_JUMP_HELD = 2
PMF_ON_GROUND = 4
PMF_TIME_WATERJUMP = 8  # pm_time is waterjump
PMF_TIME_LAND = 16  # pm_time is time before rejump
PMF_TIME_TELEPORT = 32  # pm_time is a non-moving time (a teleport, a respawn)
PMF_NO_PREDICTION = 64  # temporarily disables client prediction

# --------------------------------------------------------------------------
# Sounds, prints, muzzle flashes
# --------------------------------------------------------------------------


class SND(IntFlag):
    """svc_sound flag bits."""

    VOLUME = 1 << 0  # u8 (/255)
    ATTENUATION = 1 << 1  # u8 (/64)
    POS = 1 << 2  # pos
    ENT = 1 << 3  # i16: entity << 3 | channel
    OFFSET = 1 << 4  # u8 (ms)


PRINT_LOW = 0  # pickup messages
PRINT_MEDIUM = 1  # death messages
PRINT_HIGH = 2  # critical messages
PRINT_CHAT = 3

MZ_SILENCED = 128  # or'd into the svc_muzzleflash weapon byte

# --------------------------------------------------------------------------
# Temp entities: type -> payload layout
# --------------------------------------------------------------------------


class TE(IntEnum):
    """Temp entity types (id + Xatrix + Rogue, protocol 34)."""

    GUNSHOT = 0
    BLOOD = 1
    BLASTER = 2
    RAILTRAIL = 3
    SHOTGUN = 4
    EXPLOSION1 = 5
    EXPLOSION2 = 6
    ROCKET_EXPLOSION = 7
    GRENADE_EXPLOSION = 8
    SPARKS = 9
    SPLASH = 10
    BUBBLETRAIL = 11
    SCREEN_SPARKS = 12
    SHIELD_SPARKS = 13
    BULLET_SPARKS = 14
    LASER_SPARKS = 15
    PARASITE_ATTACK = 16
    ROCKET_EXPLOSION_WATER = 17
    GRENADE_EXPLOSION_WATER = 18
    MEDIC_CABLE_ATTACK = 19
    BFG_EXPLOSION = 20
    BFG_BIGEXPLOSION = 21
    BOSSTPORT = 22
    BFG_LASER = 23
    GRAPPLE_CABLE = 24
    WELDING_SPARKS = 25
    GREENBLOOD = 26
    BLUEHYPERBLASTER = 27
    PLASMA_EXPLOSION = 28
    TUNNEL_SPARKS = 29
    BLASTER2 = 30
    RAILTRAIL2 = 31  # never parsed by the id client: an error
    FLAME = 32  # never parsed by the id client: an error
    LIGHTNING = 33
    DEBUGTRAIL = 34
    PLAIN_EXPLOSION = 35
    FLASHLIGHT = 36
    FORCEWALL = 37
    HEATBEAM = 38
    MONSTER_HEATBEAM = 39
    STEAM = 40
    BUBBLETRAIL2 = 41
    MOREBLOOD = 42
    HEATBEAM_SPARKS = 43
    HEATBEAM_STEAM = 44
    CHAINFIST_SMOKE = 45
    ELECTRIC_SPARKS = 46
    TRACKER_EXPLOSION = 47
    TELEPORT_EFFECT = 48
    DBALL_GOAL = 49
    WIDOWBEAMOUT = 50
    NUKEBLAST = 51
    WIDOWSPLASH = 52
    EXPLOSION1_BIG = 53
    EXPLOSION1_NP = 54
    FLECHETTE = 55


# Payload layouts as field codes, read in order: "p" pos, "d" dir byte,
# "b" u8, "s" i16. TE.STEAM is special (a trailing i32 when its id != -1).
_P, _PD, _PP = "p", "pd", "pp"
TE_PAYLOADS: dict[int, str] = {
    **{t: _PD for t in (TE.GUNSHOT, TE.BLOOD, TE.BLASTER, TE.SHOTGUN, TE.SPARKS,
                        TE.SCREEN_SPARKS, TE.SHIELD_SPARKS, TE.BULLET_SPARKS, TE.GREENBLOOD,
                        TE.BLASTER2, TE.FLECHETTE, TE.MOREBLOOD, TE.HEATBEAM_SPARKS,
                        TE.HEATBEAM_STEAM, TE.ELECTRIC_SPARKS)},
    **{t: _P for t in (TE.EXPLOSION1, TE.EXPLOSION2, TE.ROCKET_EXPLOSION, TE.GRENADE_EXPLOSION,
                       TE.ROCKET_EXPLOSION_WATER, TE.GRENADE_EXPLOSION_WATER, TE.BFG_EXPLOSION,
                       TE.BFG_BIGEXPLOSION, TE.BOSSTPORT, TE.PLASMA_EXPLOSION,
                       TE.PLAIN_EXPLOSION, TE.CHAINFIST_SMOKE, TE.TRACKER_EXPLOSION,
                       TE.TELEPORT_EFFECT, TE.DBALL_GOAL, TE.NUKEBLAST, TE.WIDOWSPLASH,
                       TE.EXPLOSION1_BIG, TE.EXPLOSION1_NP)},
    **{t: _PP for t in (TE.RAILTRAIL, TE.BUBBLETRAIL, TE.BFG_LASER, TE.BLUEHYPERBLASTER,
                        TE.DEBUGTRAIL, TE.BUBBLETRAIL2)},
    **{t: "bpdb" for t in (TE.SPLASH, TE.LASER_SPARKS, TE.WELDING_SPARKS, TE.TUNNEL_SPARKS)},
    **{t: "spp" for t in (TE.PARASITE_ATTACK, TE.MEDIC_CABLE_ATTACK, TE.HEATBEAM,
                          TE.MONSTER_HEATBEAM)},
    TE.GRAPPLE_CABLE: "sppp",  # entity, start, end, offset
    TE.LIGHTNING: "sspp",  # source entity, destination entity, start, end
    TE.FLASHLIGHT: "ps",  # pos, entity
    TE.FORCEWALL: "ppb",  # start, end, color
    TE.STEAM: "sbpdbs",  # id, count, pos, dir, color, magnitude [, i32 endtime if id != -1]
    TE.WIDOWBEAMOUT: "sp",  # id, pos
}

# --------------------------------------------------------------------------
# Configstrings (game/q_shared.h, protocol 34)
# --------------------------------------------------------------------------

MAX_CLIENTS = 256
MAX_EDICTS = 1024
MAX_MODELS = 256
MAX_SOUNDS = 256
MAX_IMAGES = 256
MAX_LIGHTSTYLES = 256
MAX_ITEMS = 256
MAX_GENERAL = MAX_CLIENTS * 2

CS_NAME = 0
CS_CDTRACK = 1
CS_SKY = 2
CS_SKYAXIS = 3
CS_SKYROTATE = 4
CS_STATUSBAR = 5  # up to CS_AIRACCEL: the statusbar layout program
CS_AIRACCEL = 29
CS_MAXCLIENTS = 30
CS_MAPCHECKSUM = 31
CS_MODELS = 32  # CS_MODELS + 1 is "maps/<name>.bsp"
CS_SOUNDS = CS_MODELS + MAX_MODELS
CS_IMAGES = CS_SOUNDS + MAX_SOUNDS
CS_LIGHTS = CS_IMAGES + MAX_IMAGES
CS_ITEMS = CS_LIGHTS + MAX_LIGHTSTYLES
CS_PLAYERSKINS = CS_ITEMS + MAX_ITEMS  # "name\\model/skin" per client
CS_GENERAL = CS_PLAYERSKINS + MAX_CLIENTS
MAX_CONFIGSTRINGS = CS_GENERAL + MAX_GENERAL  # 2080


# --------------------------------------------------------------------------
# baseq2 obituary texts (game/p_client.c ClientObituary), printed at
# PRINT_MEDIUM as "<victim> <message>.\n" or "<victim> <message> <killer><suffix>\n"
# --------------------------------------------------------------------------

#: deaths with no killing player: message -> means
OBITUARY_SOLO: dict[str, str] = {
    "suicides": "suicide", "cratered": "falling", "was squished": "crush",
    "sank like a rock": "water", "melted": "slime", "does a back flip into the lava": "lava",
    "blew up": "explosive", "found a way out": "exit", "saw the light": "target_laser",
    "got blasted": "target_blaster", "was in the wrong place": "trigger_hurt",
    "tried to put the pin back in": "held_grenade",
    "should have used a smaller gun": "bfg_blast",
    **{f"tripped on {p} own grenade": "grenade_splash" for p in ("his", "her", "its")},
    **{f"blew {p} up": "rocket_splash" for p in ("himself", "herself", "itself")},
    **{f"killed {p}": "suicide" for p in ("himself", "herself", "itself")},
}

#: deaths by another player: (message, suffix) -> means
OBITUARY_KILL: dict[tuple[str, str], str] = {
    ("was blasted by", ""): "blaster",
    ("was gunned down by", ""): "shotgun",
    ("was blown away by", "'s super shotgun"): "super_shotgun",
    ("was machinegunned by", ""): "machinegun",
    ("was cut in half by", "'s chaingun"): "chaingun",
    ("was popped by", "'s grenade"): "grenade",
    ("was shredded by", "'s shrapnel"): "grenade_splash",
    ("ate", "'s rocket"): "rocket",
    ("almost dodged", "'s rocket"): "rocket_splash",
    ("was melted by", "'s hyperblaster"): "hyperblaster",
    ("was railed by", ""): "railgun",
    ("saw the pretty lights from", "'s BFG"): "bfg_laser",
    ("was disintegrated by", "'s BFG blast"): "bfg_blast",
    ("couldn't hide from", "'s BFG"): "bfg_effect",
    ("caught", "'s handgrenade"): "handgrenade",
    ("didn't see", "'s handgrenade"): "handgrenade_splash",
    ("feels", "'s pain"): "held_grenade",
    ("tried to invade", "'s personal space"): "telefrag",
}
